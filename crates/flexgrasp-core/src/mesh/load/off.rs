//! OFF (Object File Format) loading, with per-face colours as Klamp't terrains use them.
//!
//! Accepts `OFF`, `COFF` (vertex colours), `NOFF` (normals, ignored) and `CNOFF` headers, `#`
//! comments, polygons of any size (fan-triangulated) and face colours as floats in [0, 1] or
//! integers in [0, 255]. Counts in the header are checked against the face cap and against what
//! the file really holds before anything large is allocated.

use glam::Vec3;

use super::{LoadOptions, LoadedMesh, MeshError, MeshFormat};
use crate::mesh::{DEFAULT_MESH_COLOR, RawMesh, Rgba, TriangleMesh};

const FORMAT: MeshFormat = MeshFormat::Off;

/// Loads OFF bytes.
pub fn load_off(bytes: &[u8], options: &LoadOptions) -> Result<LoadedMesh, MeshError> {
    let text = String::from_utf8_lossy(bytes);
    // Non-empty lines with comments removed, with their 1-based numbers.
    let mut lines = text.lines().enumerate().filter_map(|(i, l)| {
        let l = l.split('#').next().unwrap_or_default().trim();
        (!l.is_empty()).then_some((i + 1, l))
    });
    let not_off = |reason: &str| MeshError::NotAMesh {
        format: FORMAT,
        reason: reason.to_owned(),
    };
    let (first_line, first) = lines.next().ok_or_else(|| not_off("the file is empty"))?;
    let mut words: Vec<&str> = first.split_whitespace().collect();
    let header = words.first().copied().unwrap_or_default();
    let (vertex_colors, vertex_normals) = if let Some(prefix) = header.strip_suffix("OFF") {
        if !prefix.chars().all(|c| matches!(c, 'C' | 'N' | 'S' | 'T')) {
            return Err(not_off(&format!("unsupported header '{header}'")));
        }
        words.remove(0);
        (prefix.contains('C'), prefix.contains('N'))
    } else if header.parse::<usize>().is_ok() {
        (false, false)
    } else {
        return Err(not_off(&format!(
            "expected an 'OFF' header, found '{}'",
            truncate(first)
        )));
    };
    let (counts_line, counts) = if words.is_empty() {
        let (n, l) = lines.next().ok_or_else(|| MeshError::Truncated {
            format: FORMAT,
            detail: "the header has no vertex and face counts".to_owned(),
        })?;
        (n, l.split_whitespace().collect::<Vec<_>>())
    } else {
        (first_line, words)
    };
    let parse_count = |i: usize, what: &str| -> Result<usize, MeshError> {
        counts
            .get(i)
            .and_then(|w| w.parse::<u64>().ok())
            // Saturate (wasm's usize is 32 bits): a huge count then fails the cap or size check.
            .map(|n| usize::try_from(n).unwrap_or(usize::MAX))
            .ok_or_else(|| MeshError::Parse {
                format: FORMAT,
                line: counts_line,
                message: format!("expected the {what} count as a whole number"),
            })
    };
    let vertex_count = parse_count(0, "vertex")?;
    let face_count = parse_count(1, "face")?;
    options.check_face_count(FORMAT, face_count)?;
    // Each vertex needs at least 6 bytes ("0 0 0\n"), each face 8 ("3 0 1 2\n").
    if vertex_count
        .saturating_mul(6)
        .saturating_add(face_count.saturating_mul(8))
        > bytes.len()
    {
        return Err(MeshError::Truncated {
            format: FORMAT,
            detail: format!(
                "the header announces {vertex_count} vertices and {face_count} faces, more than the file can hold"
            ),
        });
    }

    let mut positions = Vec::with_capacity(vertex_count);
    let mut colors_of_vertices = Vec::with_capacity(if vertex_colors { vertex_count } else { 0 });
    for vertex in 0..vertex_count {
        let (line, l) = lines.next().ok_or_else(|| MeshError::Truncated {
            format: FORMAT,
            detail: format!("{vertex} of {vertex_count} vertices found"),
        })?;
        let numbers = parse_numbers(l, line)?;
        if numbers.len() < 3 {
            return Err(MeshError::Parse {
                format: FORMAT,
                line,
                message: format!(
                    "vertex {vertex} needs 3 coordinates, found {}",
                    numbers.len()
                ),
            });
        }
        let p = Vec3::new(numbers[0], numbers[1], numbers[2]);
        if !p.is_finite() {
            return Err(MeshError::NonFinite {
                format: Some(FORMAT),
                line: Some(line),
                vertex,
            });
        }
        positions.push(p);
        if vertex_colors {
            let start = if vertex_normals { 6 } else { 3 };
            colors_of_vertices.push(
                color_from(numbers.get(start..).unwrap_or_default()).unwrap_or(DEFAULT_MESH_COLOR),
            );
        }
    }

    let mut raw = RawMesh {
        positions,
        ..RawMesh::default()
    };
    for face in 0..face_count {
        let (line, l) = lines.next().ok_or_else(|| MeshError::Truncated {
            format: FORMAT,
            detail: format!("{face} of {face_count} faces found"),
        })?;
        let mut words = l.split_whitespace();
        let corners: usize =
            words
                .next()
                .and_then(|w| w.parse().ok())
                .ok_or_else(|| MeshError::Parse {
                    format: FORMAT,
                    line,
                    message: format!("face {face} must start with its number of corners"),
                })?;
        if corners < 3 {
            return Err(MeshError::Parse {
                format: FORMAT,
                line,
                message: format!("face {face} has {corners} corner(s); a face needs at least 3"),
            });
        }
        let rest: Vec<&str> = words.collect();
        if rest.len() < corners {
            return Err(MeshError::Parse {
                format: FORMAT,
                line,
                message: format!(
                    "face {face} announces {corners} corners but lists {}",
                    rest.len()
                ),
            });
        }
        let mut indices = Vec::with_capacity(corners);
        for word in &rest[..corners] {
            let index: i64 = word.parse().map_err(|_| MeshError::Parse {
                format: FORMAT,
                line,
                message: format!("face {face}: '{word}' is not a vertex index"),
            })?;
            if index < 0 || index as usize >= vertex_count {
                return Err(MeshError::IndexOutOfRange {
                    format: Some(FORMAT),
                    line: Some(line),
                    face,
                    index,
                    vertex_count,
                });
            }
            indices.push(index as u32);
        }
        let face_color = color_from(&parse_numbers(&rest[corners..].join(" "), line)?);
        for k in 1..corners - 1 {
            let triangle = [indices[0], indices[k], indices[k + 1]];
            let color = face_color.unwrap_or_else(|| {
                if vertex_colors {
                    average(triangle.map(|i| colors_of_vertices[i as usize]))
                } else {
                    DEFAULT_MESH_COLOR
                }
            });
            raw.triangles.push(triangle);
            raw.colors.push(color);
        }
        options.check_face_count(FORMAT, raw.triangles.len())?;
    }
    let (mesh, warnings) = TriangleMesh::from_raw(raw).map_err(|e| e.with_format(FORMAT))?;
    Ok(LoadedMesh { mesh, warnings })
}

fn truncate(s: &str) -> String {
    s.chars().take(40).collect()
}

fn parse_numbers(l: &str, line: usize) -> Result<Vec<f32>, MeshError> {
    l.split_whitespace()
        .map(|w| {
            w.parse::<f32>().map_err(|_| MeshError::Parse {
                format: FORMAT,
                line,
                message: format!("'{}' is not a number", truncate(w)),
            })
        })
        .collect()
}

/// A colour from 3 or 4 numbers: floats in [0, 1], or integers in [0, 255] when any exceeds 1.
fn color_from(numbers: &[f32]) -> Option<Rgba> {
    if numbers.len() < 3 {
        return None;
    }
    let scale = if numbers.iter().any(|&c| c > 1.0) {
        255.0
    } else {
        1.0
    };
    let alpha = numbers.get(3).copied().unwrap_or(scale);
    Some(
        Rgba([
            numbers[0] / scale,
            numbers[1] / scale,
            numbers[2] / scale,
            alpha / scale,
        ])
        .clamped(),
    )
}

fn average(colors: [Rgba; 3]) -> Rgba {
    let mut sum = [0.0; 4];
    for c in colors {
        for (s, v) in sum.iter_mut().zip(c.0) {
            *s += v / 3.0;
        }
    }
    Rgba(sum)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str) -> Result<LoadedMesh, MeshError> {
        load_off(text.as_bytes(), &LoadOptions::default())
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn face_colours_as_klampt_terrains_use_them() {
        let text = "OFF\n# a tetrahedron\n4 4 6\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n\
                    3 0 2 1 255 0 0\n3 0 1 3 0.5 0.5 0.5\n3 0 3 2 1 0 0 1\n3 1 2 3\n";
        let mesh = load(text).expect("loads").mesh;
        assert_eq!(mesh.face_count(), 4);
        assert_eq!(mesh.forbidden(), &[true, false, true, false]);
        assert!(mesh.signed_volume() > 0.0);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn coff_quads_and_counts_on_header_line() {
        let text =
            "COFF 4 1 0\n0 0 0 1 0 0 1\n1 0 0 1 0 0 1\n1 1 0 1 0 0 1\n0 1 0 1 0 0 1\n4 0 1 2 3\n";
        let mesh = load(text).expect("loads").mesh;
        assert_eq!(mesh.face_count(), 2);
        assert_eq!(mesh.forbidden_count(), 2);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn bad_off_files_are_explained() {
        let cases: &[(&str, &str)] = &[
            ("", "not a OFF mesh: the file is empty"),
            ("PLY\n3 1 0\n", "not a OFF mesh: expected an 'OFF' header"),
            (
                "OFF\n3 1 0\n0.000 0.000 0.000\n1.000 0.000 0.000\n",
                "truncated OFF file: 2 of 3 vertices",
            ),
            (
                "OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
                "truncated OFF file: 1 of 2 faces",
            ),
            (
                "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 5\n",
                "OFF line 6: face 0 uses vertex index 5, but there are 3 vertices",
            ),
            (
                "OFF\n3 1 0\n0 0 0\n1 inf 0\n0 1 0\n3 0 1 2\n",
                "OFF line 4: vertex 1 has a coordinate that is not a finite number",
            ),
            (
                "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n2 0 1\n",
                "OFF line 6: face 0 has 2 corner(s)",
            ),
            (
                "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1\n",
                "OFF line 6: face 0 announces 3 corners but lists 2",
            ),
            ("OFF\nthree 1 0\n", "OFF line 2: expected the vertex count"),
            ("OFF\n3 99999999999 0\n", "more than the limit"),
            ("OFF\n300000 1 0\n0 0 0\n", "more than the file can hold"),
        ];
        for (text, expected) in cases {
            let error = load(text).expect_err(text).to_string();
            assert!(
                error.contains(expected),
                "for {text:?}: got '{error}', expected '{expected}'"
            );
        }
    }
}
