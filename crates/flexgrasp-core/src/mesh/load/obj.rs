//! Wavefront OBJ (+ MTL) loading through `tobj`, with line-accurate errors.
//!
//! `tobj` does the parsing (objects and groups merged, polygons fan-triangulated, `usemtl` per
//! face group, `v x y z r g b` vertex colours). Before handing it the text we check every face
//! line ourselves — vertex count, index syntax and range — so a bad file gets an error naming its
//! line and face, and `tobj` never sees an index it could overflow on. Polylines (`l`) are skipped.

use std::borrow::Cow;
use std::cell::RefCell;
use std::io::Cursor;

use glam::Vec3;

use super::{LoadOptions, LoadedMesh, MeshError, MeshFormat, MtlFile};
use crate::mesh::{DEFAULT_MESH_COLOR, MeshWarning, RawMesh, Rgba, TriangleMesh};

const FORMAT: MeshFormat = MeshFormat::Obj;

/// Loads OBJ bytes. `mtl_files` are the material libraries the user supplied with it: the one
/// whose name matches the OBJ's `mtllib` is used, or the only one given when none matches. A
/// missing or unreadable MTL is a warning (geometry loads with the default colour), not an error.
pub fn load_obj(
    bytes: &[u8],
    mtl_files: &[MtlFile<'_>],
    options: &LoadOptions,
) -> Result<LoadedMesh, MeshError> {
    let text = String::from_utf8_lossy(bytes);
    let scan = scan_lines(&text, options)?;
    if scan.faces == 0 {
        return Err(if scan.vertices == 0 {
            MeshError::NotAMesh {
                format: FORMAT,
                reason: "no 'v' vertex or 'f' face lines found".to_owned(),
            }
        } else {
            MeshError::Empty {
                format: Some(FORMAT),
            }
        });
    }

    let requested = RefCell::new(Vec::<(String, Option<String>)>::new());
    let material_loader = |path: &std::path::Path| {
        let wanted = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let found = mtl_files
            .iter()
            .find(|m| file_name(m.name).eq_ignore_ascii_case(&wanted))
            .or(if mtl_files.len() == 1 {
                mtl_files.first()
            } else {
                None
            });
        let result = match found {
            Some(mtl) => check_mtl(mtl.bytes).and_then(|()| {
                tobj::load_mtl_buf(&mut Cursor::new(mtl.bytes)).map_err(|e| e.to_string())
            }),
            None => Err("not supplied (select the MTL file together with the OBJ)".to_owned()),
        };
        // Warnings name the file that was read (a user's `--mtl` may be another name).
        let name = found.map_or(wanted, |m| m.name.to_owned());
        requested
            .borrow_mut()
            .push((name, result.as_ref().err().cloned()));
        result.map_err(|_| tobj::LoadError::OpenFileFailed)
    };
    let tobj_options = tobj::LoadOptions {
        single_index: false,
        triangulate: true,
        ignore_points: true,
        ignore_lines: true,
    };
    // Polylines are not surfaces; `tobj` would read an `l` line of 3 or more points as a face, so
    // its keyword becomes a comment (same length, so line numbers and offsets stay).
    let tobj_text = if scan.polylines.is_empty() {
        Cow::Borrowed(text.as_ref())
    } else {
        let mut hidden = text.to_string();
        for &at in &scan.polylines {
            hidden.replace_range(at..at + 1, "#");
        }
        Cow::Owned(hidden)
    };
    let (models, materials) = tobj::load_obj_buf(
        &mut Cursor::new(tobj_text.as_bytes()),
        &tobj_options,
        material_loader,
    )
    .map_err(|error| diagnose(&text, error))?;

    let mut warnings = Vec::new();
    for (name, error) in requested.into_inner() {
        if let Some(reason) = error {
            warnings.push(MeshWarning::MaterialLibraryUnreadable { name, reason });
        }
    }
    if scan.mtllib_lines == 0 && !mtl_files.is_empty() {
        warnings.push(MeshWarning::Other {
            message:
                "the OBJ names no material library (no 'mtllib' line); the given MTL was not used"
                    .to_owned(),
        });
    }
    let materials = materials.unwrap_or_default();

    let mut raw = RawMesh::default();
    for model in &models {
        let mesh = &model.mesh;
        let base = raw.positions.len() as u32;
        raw.positions.extend(
            mesh.positions
                .chunks_exact(3)
                .map(|p| Vec3::new(p[0], p[1], p[2])),
        );
        let material_color = match mesh.material_id {
            Some(id) => match materials.get(id) {
                Some(material) => material
                    .diffuse
                    .map(|[r, g, b]| Rgba([r, g, b, material.dissolve.unwrap_or(1.0)]).clamped()),
                None => None,
            },
            None => None,
        };
        if mesh.material_id.is_some() && material_color.is_none() && !materials.is_empty() {
            warnings.push(MeshWarning::UnknownMaterial {
                group: model.name.clone(),
            });
        }
        let vertex_colors = &mesh.vertex_color;
        for triangle in mesh.indices.chunks_exact(3) {
            let color = if vertex_colors.len() == mesh.positions.len() {
                average_vertex_color(vertex_colors, triangle)
            } else {
                material_color.unwrap_or(DEFAULT_MESH_COLOR)
            };
            raw.triangles
                .push([triangle[0] + base, triangle[1] + base, triangle[2] + base]);
            raw.colors.push(color);
        }
    }
    options.check_face_count(FORMAT, raw.triangles.len())?;
    if raw.positions.iter().any(|p| !p.is_finite()) {
        return Err(first_non_finite_vertex(&text));
    }
    let (mesh, mut build_warnings) =
        TriangleMesh::from_raw(raw).map_err(|e| e.with_format(FORMAT))?;
    warnings.append(&mut build_warnings);
    Ok(LoadedMesh { mesh, warnings })
}

/// Rejects MTL text `tobj` would panic on: a colour line (`Ka`, `Kd`, `Ks`, `Ke`) with fewer than
/// three values (`tobj` collects them into a `[f32; 3]` with `unwrap`). Lines are split as `tobj`
/// splits them.
fn check_mtl(bytes: &[u8]) -> Result<(), String> {
    for (index, line) in bytes.split(|&b| b == b'\n').enumerate() {
        let line = String::from_utf8_lossy(line);
        let mut words = line.split_whitespace();
        if let Some(keyword @ ("Ka" | "Kd" | "Ks" | "Ke")) = words.next()
            && words.take(3).count() < 3
        {
            return Err(format!(
                "line {}: '{keyword}' needs three numbers (r g b)",
                index + 1
            ));
        }
    }
    Ok(())
}

fn file_name(path: &str) -> &str {
    path.rsplit(['/', '\\']).next().unwrap_or(path)
}

fn average_vertex_color(vertex_colors: &[f32], triangle: &[u32]) -> Rgba {
    let mut sum = [0.0f32; 3];
    for &v in triangle {
        let v = v as usize * 3;
        for (channel, s) in sum.iter_mut().enumerate() {
            *s += vertex_colors.get(v + channel).copied().unwrap_or(0.0);
        }
    }
    Rgba::rgb(sum[0] / 3.0, sum[1] / 3.0, sum[2] / 3.0).clamped()
}

/// What the line scan found.
struct Scan {
    vertices: usize,
    faces: usize,
    mtllib_lines: usize,
    /// Byte offsets of the `l` keyword of polyline lines, which are not surfaces: they are hidden
    /// from `tobj` (which would turn an `l` line of 3 or more points into a face).
    polylines: Vec<usize>,
}

/// One kind of indexed data a face corner refers to: `v` (0), `vt` (1) or `vn` (2).
#[derive(Default)]
struct Indexed {
    /// Elements defined so far (all of them at the end of the scan).
    count: usize,
    /// The largest positive (1-based) index used, with its line and face.
    max_positive: (i64, usize, usize),
    /// The first zero index or relative index reaching before the first element:
    /// (index, line, face, elements defined at that line).
    first_bad: Option<(i64, usize, usize, usize)>,
}

/// Checks the face lines (so `tobj` only sees valid indices) and the face cap, in one pass over
/// the text. Lines are split into words exactly as `tobj` does (`\n`, then Unicode whitespace), so
/// every line `tobj` reads as a face is checked here. Positive indices may refer to vertices
/// defined later, so they are checked against the total at the end (and the offending line found
/// by a second pass only then).
fn scan_lines(text: &str, options: &LoadOptions) -> Result<Scan, MeshError> {
    let mut indexed: [Indexed; 3] = Default::default();
    let mut face = 0usize;
    let mut triangles = 0usize;
    let mut mtllib_lines = 0usize;
    let mut polylines = Vec::new();
    let mut line_start = 0usize;
    for (line_index, line) in text.split('\n').enumerate() {
        let keyword_at = line_start + (line.len() - line.trim_start().len());
        line_start += line.len() + 1;
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => indexed[0].count += 1,
            Some("vt") => indexed[1].count += 1,
            Some("vn") => indexed[2].count += 1,
            Some("f") => {
                let corners = check_face_line(words, face, line_index + 1, &mut indexed)
                    .map_err(|e| e.at_line(line_index + 1))?;
                triangles += corners - 2;
                face += 1;
            }
            Some("l") => polylines.push(keyword_at),
            Some("mtllib") => mtllib_lines += 1,
            _ => {}
        }
    }
    // After the whole scan (cheap: nothing is stored per face), so that the count is the file's.
    options.check_face_count(FORMAT, triangles)?;
    let [vertices, texcoords, normals] = &indexed;
    if vertices.max_positive.0 > vertices.count as i64 {
        return Err(first_face_beyond(text, vertices.count));
    }
    // `tobj` ignores texture and normal indices when the file has no `vt` / `vn` at all.
    for (data, what, keyword) in [
        (texcoords, "texture coordinate", "vt"),
        (normals, "normal", "vn"),
    ] {
        if data.count == 0 {
            continue;
        }
        let bad = data.first_bad.or_else(|| {
            let (index, line, face) = data.max_positive;
            (index > data.count as i64).then_some((index, line, face, data.count))
        });
        if let Some((index, line, face, count)) = bad {
            return Err(MeshError::Parse {
                format: FORMAT,
                line,
                message: format!(
                    "face {face} uses {what} index {index}, but there are {count} '{keyword}' lines \
                     (indices start at 1, negative ones count back from the last)"
                ),
            });
        }
    }
    Ok(Scan {
        vertices: vertices.count,
        faces: face,
        mtllib_lines,
        polylines,
    })
}

/// A face-line problem before its line number is known.
enum FaceLineError {
    Parse(String),
    Index {
        face: usize,
        index: i64,
        vertex_count: usize,
    },
}

impl FaceLineError {
    fn at_line(self, line: usize) -> MeshError {
        match self {
            FaceLineError::Parse(message) => MeshError::Parse {
                format: FORMAT,
                line,
                message,
            },
            FaceLineError::Index {
                face,
                index,
                vertex_count,
            } => MeshError::Parse {
                format: FORMAT,
                line,
                message: bad_vertex_index(face, index, vertex_count),
            },
        }
    }
}

/// Parses an optionally signed decimal integer that fits in an i64 with room to spare.
fn parse_index(text: &str) -> Option<i64> {
    let text = text.as_bytes();
    let (negative, digits) = match text {
        [b'-', rest @ ..] => (true, rest),
        [b'+', rest @ ..] => (false, rest),
        _ => (false, text),
    };
    if digits.is_empty() || digits.len() > 15 || !digits.iter().all(u8::is_ascii_digit) {
        return None;
    }
    let value = digits
        .iter()
        .fold(0i64, |v, d| v * 10 + i64::from(d - b'0'));
    Some(if negative { -value } else { value })
}

/// Checks the corners of one face line (the words after the `f`); returns the number of corners.
/// Vertex indices that are zero or reach before the first vertex are errors right away; texture
/// and normal ones are recorded in `indexed` and judged at the end of the scan.
fn check_face_line(
    words: std::str::SplitWhitespace<'_>,
    face: usize,
    line: usize,
    indexed: &mut [Indexed; 3],
) -> Result<usize, FaceLineError> {
    let mut corners = 0usize;
    for word in words {
        corners += 1;
        let shown = || word.chars().take(40).collect::<String>();
        let mut parts = word.split('/');
        let index = parts.next().and_then(parse_index).ok_or_else(|| {
            FaceLineError::Parse(format!("face {face}: '{}' is not a vertex index", shown()))
        })?;
        let vertices = &mut indexed[0];
        if index > 0 {
            if index > vertices.max_positive.0 {
                vertices.max_positive = (index, line, face);
            }
        } else if index == 0 || (vertices.count as i64) + index < 0 {
            return Err(FaceLineError::Index {
                face,
                index,
                vertex_count: vertices.count,
            });
        }
        for (kind, part) in parts.enumerate() {
            let not_a_triple = || {
                FaceLineError::Parse(format!(
                    "face {face}: '{}' is not a valid vertex/texture/normal index triple",
                    shown()
                ))
            };
            let data = indexed.get_mut(kind + 1).ok_or_else(not_a_triple)?;
            if part.is_empty() {
                continue;
            }
            let index = parse_index(part).ok_or_else(not_a_triple)?;
            if index > 0 {
                if index > data.max_positive.0 {
                    data.max_positive = (index, line, face);
                }
            } else if (index == 0 || (data.count as i64) + index < 0) && data.first_bad.is_none() {
                data.first_bad = Some((index, line, face, data.count));
            }
        }
    }
    if corners < 3 {
        return Err(FaceLineError::Parse(format!(
            "face {face} has {corners} corner(s); a face needs at least 3"
        )));
    }
    Ok(corners)
}

/// What is wrong with vertex `index` as written in face `face` (0-based) of an OBJ file with
/// `vertex_count` vertices (so far, for a negative index): OBJ numbers vertices from 1, and
/// negative numbers count back from the last one read.
fn bad_vertex_index(face: usize, index: i64, vertex_count: usize) -> String {
    if index == 0 {
        format!("face {face} uses vertex 0, but OBJ numbers vertices from 1")
    } else if index < 0 {
        format!(
            "face {face} uses vertex {index}, which counts back past the first of the \
             {vertex_count} vertices before it"
        )
    } else {
        format!(
            "face {face} uses vertex {index}, but there are {vertex_count} vertices (numbered \
             from 1)"
        )
    }
}

/// The error for the first face line with a positive index beyond the `total` vertices.
fn first_face_beyond(text: &str, total: usize) -> MeshError {
    let mut face = 0usize;
    for (line_index, line) in text.split('\n').enumerate() {
        let mut words = line.split_whitespace();
        if words.next() == Some("f") {
            let mut indexed: [Indexed; 3] = Default::default();
            indexed[0].count = usize::MAX / 4;
            let _ = check_face_line(words, face, line_index + 1, &mut indexed);
            let max = indexed[0].max_positive.0;
            if max > total as i64 {
                return MeshError::Parse {
                    format: FORMAT,
                    line: line_index + 1,
                    message: bad_vertex_index(face, max, total),
                };
            }
            face += 1;
        }
    }
    MeshError::Invalid {
        reason: "a face uses a vertex index beyond the vertex count".to_owned(),
    }
}

/// Turns a `tobj` error into one naming the offending line, by finding the first line of the kind
/// the error is about that fails to parse.
fn diagnose(text: &str, error: tobj::LoadError) -> MeshError {
    use tobj::LoadError as E;
    let keyword: &[&str] = match error {
        E::PositionParseError | E::ColorParseError | E::ScalingByZeroError => &["v"],
        E::NormalParseError => &["vn"],
        E::TexcoordParseError => &["vt"],
        E::FaceParseError | E::InvalidPolygon | E::FaceVertexOutOfBounds => &["f"],
        E::FaceTexCoordOutOfBounds => &["f", "vt"],
        E::FaceNormalOutOfBounds => &["f", "vn"],
        E::FaceColorOutOfBounds => {
            return MeshError::Parse {
                format: FORMAT,
                line: first_vertex_line_without_color(text).unwrap_or(1),
                message: "some vertices have colours ('v x y z r g b') and others do not"
                    .to_owned(),
            };
        }
        E::MaterialParseError | E::InvalidObjectName => &["usemtl", "newmtl", "o", "g"],
        _ => &[],
    };
    let bad_numbers = match error {
        E::PositionParseError | E::ColorParseError => first_bad_number_line(text, "v", 3),
        E::NormalParseError => first_bad_number_line(text, "vn", 3),
        E::TexcoordParseError => first_bad_number_line(text, "vt", 1),
        _ => None,
    };
    if let Some(found) = bad_numbers {
        return found;
    }
    let line = text.lines().position(|l| {
        l.split_whitespace()
            .next()
            .is_some_and(|w| keyword.contains(&w))
    });
    match (line, error) {
        (_, E::ReadError) => MeshError::NotAMesh {
            format: FORMAT,
            reason: "the text could not be read".to_owned(),
        },
        (Some(line), error) => MeshError::Parse {
            format: FORMAT,
            line: line + 1,
            message: error.to_string(),
        },
        (None, error) => MeshError::NotAMesh {
            format: FORMAT,
            reason: error.to_string(),
        },
    }
}

/// The first line starting with `keyword` whose first `count` numbers do not parse, or are not
/// finite.
fn first_bad_number_line(text: &str, keyword: &str, count: usize) -> Option<MeshError> {
    let mut vertex = 0usize;
    for (index, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        if words.next() != Some(keyword) {
            continue;
        }
        let numbers: Vec<&str> = words.collect();
        let parsed: Vec<Option<f32>> = numbers.iter().map(|w| w.parse::<f32>().ok()).collect();
        if numbers.len() < count || parsed.iter().any(Option::is_none) {
            return Some(MeshError::Parse {
                format: FORMAT,
                line: index + 1,
                message: format!(
                    "'{keyword}' line {vertex} needs {count} or more numbers, found '{}'",
                    numbers.join(" ")
                ),
            });
        }
        if parsed.iter().flatten().any(|x| !x.is_finite()) && keyword == "v" {
            return Some(MeshError::NonFinite {
                format: Some(FORMAT),
                line: Some(index + 1),
                vertex,
            });
        }
        vertex += 1;
    }
    None
}

fn first_non_finite_vertex(text: &str) -> MeshError {
    first_bad_number_line(text, "v", 3).unwrap_or(MeshError::NonFinite {
        format: Some(FORMAT),
        line: None,
        vertex: 0,
    })
}

fn first_vertex_line_without_color(text: &str) -> Option<usize> {
    text.lines()
        .position(|l| {
            let mut words = l.split_whitespace();
            words.next() == Some("v") && words.count() < 6
        })
        .map(|i| i + 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str) -> Result<LoadedMesh, MeshError> {
        load_obj(text.as_bytes(), &[], &LoadOptions::default())
    }

    const QUAD_MTL: &str = "newmtl body\nKd 0.2 0.4 0.6\nnewmtl fragile\nKd 1 0 0\n";
    const QUADS: &str = "mtllib quads.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\n\
                         o first\nusemtl body\nf 1 2 3 4\ng second\nusemtl fragile\nf 1 2 6 5\n";

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn groups_merge_polygons_triangulate_and_materials_colour_faces() {
        let mtl = [MtlFile {
            name: "some/dir/quads.mtl",
            bytes: QUAD_MTL.as_bytes(),
        }];
        let loaded = load_obj(QUADS.as_bytes(), &mtl, &LoadOptions::default()).expect("loads");
        assert!(loaded.warnings.is_empty(), "{:?}", loaded.warnings);
        let mesh = loaded.mesh;
        assert_eq!(mesh.face_count(), 4);
        assert_eq!(
            mesh.vertex_count(),
            6,
            "shared vertices are welded across groups"
        );
        assert_eq!(mesh.forbidden(), &[false, false, true, true]);
        assert_eq!(mesh.colors()[0], Rgba::rgb(0.2, 0.4, 0.6));
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn missing_or_broken_mtl_warns_and_keeps_geometry() {
        let loaded = load(QUADS).expect("geometry loads");
        assert_eq!(loaded.mesh.face_count(), 4);
        assert_eq!(loaded.mesh.forbidden_count(), 0);
        assert!(matches!(
            loaded.warnings.first(),
            Some(MeshWarning::MaterialLibraryUnreadable { name, .. }) if name == "quads.mtl"
        ));
        let broken = [MtlFile {
            name: "quads.mtl",
            bytes: b"newmtl body\nKd 1 zero 0\n",
        }];
        let loaded =
            load_obj(QUADS.as_bytes(), &broken, &LoadOptions::default()).expect("geometry loads");
        assert_eq!(loaded.mesh.face_count(), 4);
        assert!(
            loaded
                .warnings
                .iter()
                .any(|w| matches!(w, MeshWarning::MaterialLibraryUnreadable { .. }))
        );
        // A user's MTL under another name (the CLI's `--mtl`) is the one the warning names.
        let other = [MtlFile {
            name: "/tmp/mine.mtl",
            bytes: b"newmtl body\nKd 1 zero 0\n",
        }];
        let loaded =
            load_obj(QUADS.as_bytes(), &other, &LoadOptions::default()).expect("geometry loads");
        assert!(
            loaded.warnings.iter().any(|w| matches!(
                w,
                MeshWarning::MaterialLibraryUnreadable { name, .. } if name == "/tmp/mine.mtl"
            )),
            "{:?}",
            loaded.warnings
        );
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn vertex_colours_make_red_faces_forbidden() {
        let text = "v 0 0 0 1 0 0\nv 1 0 0 1 0 0\nv 0 1 0 1 0 0\nv 0 0 1 0 0 1\nf 1 2 3\nf 1 2 4\n";
        let mesh = load(text).expect("loads").mesh;
        assert_eq!(mesh.forbidden(), &[true, false]);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn bad_files_name_line_and_face() {
        let cases: &[(&str, &str)] = &[
            (
                "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n",
                "OBJ line 4: face 0 uses vertex 4, but there are 3 vertices (numbered from 1)",
            ),
            (
                "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 -7 2\n",
                "OBJ line 5: face 1 uses vertex -7, which counts back past the first of the 3 vertices",
            ),
            (
                "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 0\n",
                "OBJ line 4: face 0 uses vertex 0, but OBJ numbers vertices from 1",
            ),
            (
                "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n",
                "OBJ line 4: face 0 has 2 corner(s)",
            ),
            (
                "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 x 3\n",
                "OBJ line 4: face 0: 'x' is not a vertex index",
            ),
            ("v 0 0 0\nv 1 zero 0\nv 0 1 0\nf 1 2 3\n", "OBJ line 2:"),
            (
                "v 0 0 0\nv 1 nan 0\nv 0 1 0\nf 1 2 3\n",
                "OBJ line 2: vertex 1 has a coordinate that is not a finite number",
            ),
            ("v 0 0 0\nv 1 0 0\nv 0 1 0\n", "OBJ: mesh has no faces"),
            ("hello world\n", "not a OBJ mesh"),
            ("", "not a OBJ mesh"),
            (
                "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n",
                "OBJ: mesh has no faces",
            ),
            (
                "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 -9223372036854775808 2\n",
                "OBJ line 4: face 0: '-9223372036854775808' is not a vertex index",
            ),
        ];
        for (text, expected) in cases {
            let error = load(text).expect_err(text).to_string();
            assert!(
                error.contains(expected),
                "for {text:?}: got '{error}', expected '{expected}'"
            );
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn face_cap_is_checked_before_parsing() {
        let options = LoadOptions { max_faces: 1 };
        let error = load_obj(QUADS.as_bytes(), &[], &options).expect_err("too many");
        // The file's count (two quads, four triangles), not where the scan passed the cap.
        assert!(
            matches!(
                error,
                MeshError::TooManyFaces {
                    faces: 4,
                    max: 1,
                    ..
                }
            ),
            "{error}"
        );
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn mtl_colour_line_with_too_few_values_is_a_warning_not_a_panic() {
        // Fuzz find (load_obj, minimised): `tobj` unwraps `Ke` / `Kd` values into a [f32; 3].
        let mtl = [MtlFile {
            name: "x.mtl",
            bytes: b"Ke",
        }];
        let error = load_obj(
            b"mtllib\nv \nf 2 3 3\nv \nv ",
            &mtl,
            &LoadOptions::default(),
        )
        .expect_err("'v' lines without numbers");
        assert!(matches!(error, MeshError::Parse { line: 2, .. }), "{error}");

        let mtl = [MtlFile {
            name: "quads.mtl",
            bytes: b"newmtl body\nKd 0.2 0.4\n",
        }];
        let loaded = load_obj(QUADS.as_bytes(), &mtl, &LoadOptions::default()).expect("loads");
        assert_eq!(loaded.mesh.face_count(), 4);
        assert!(
            loaded.warnings.iter().any(|w| matches!(
                w,
                MeshWarning::MaterialLibraryUnreadable { reason, .. }
                    if reason.contains("line 2: 'Kd' needs three numbers")
            )),
            "{:?}",
            loaded.warnings
        );
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn texture_and_normal_indices_are_checked_before_tobj() {
        // `tobj` turns a relative index before the first element into a huge usize and overflows
        // multiplying it (a panic with overflow checks).
        const TRIANGLE: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n";
        let cases: &[(&str, &str)] = &[
            (
                "f 1//-5 2//1 3//1\n",
                "OBJ line 6: face 0 uses normal index -5, but there are 1 'vn' lines",
            ),
            (
                "f 1/-2 2/1 3/1\n",
                "OBJ line 6: face 0 uses texture coordinate index -2, but there are 1 'vt' lines",
            ),
            (
                "f 1 2 3\nf 1/1 2/9 3/1\n",
                "OBJ line 7: face 1 uses texture coordinate index 9",
            ),
            // Keywords separated by whitespace other than space or tab are still face lines.
            (
                "f 1 2 3\n\u{b}f\u{c}1/-5 2 3\n",
                "OBJ line 7: face 1 uses texture coordinate index -5",
            ),
        ];
        for (faces, expected) in cases {
            let text = format!("{TRIANGLE}{faces}");
            let error = load(&text).expect_err(&text).to_string();
            assert!(
                error.contains(expected),
                "for {text:?}: got '{error}', expected '{expected}'"
            );
        }
        // Without any `vt` / `vn`, `tobj` ignores those indices, and so do we.
        let loaded = load("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/-5/0 2/7/7 3\n").expect("loads");
        assert_eq!(loaded.mesh.face_count(), 1);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn polylines_are_not_faces() {
        // `tobj` reads `l` lines of 3+ points as faces, and their indices were not checked.
        let text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nvt 0 0\nf 1 2 3\nl 1 2 4\nl 1/-5 2 3\n";
        let loaded = load(text).expect("loads");
        assert_eq!(loaded.mesh.face_count(), 1);
        let error = load("v 0 0 0\nv 1 0 0\nv 0 1 0\nl 1 2 3\n").expect_err("no faces");
        assert!(matches!(error, MeshError::Empty { .. }), "{error}");
    }
}
