//! STL loading, binary and ASCII.
//!
//! Binary files are recognised by their exact size (84 + 50 bytes per triangle), so a binary
//! header that happens to start with `solid` is still read as binary. Per-face colours in the
//! attribute bytes are read in both common conventions (VisCAM/SolidView: bit 15 set, red in the
//! high bits; Materialise: `COLOR=` in the header, red in the low bits). STL has no shared vertices:
//! identical corners are welded by [`TriangleMesh::from_raw`].

use glam::Vec3;

use super::{LoadOptions, LoadedMesh, MeshError, MeshFormat};
use crate::mesh::{DEFAULT_MESH_COLOR, RawMesh, Rgba, TriangleMesh};

const FORMAT: MeshFormat = MeshFormat::Stl;
const HEADER_BYTES: usize = 80;
const TRIANGLE_BYTES: usize = 50;

/// Loads STL bytes (binary or ASCII).
pub fn load_stl(bytes: &[u8], options: &LoadOptions) -> Result<LoadedMesh, MeshError> {
    let binary_count = binary_triangle_count(bytes);
    let exact_binary = binary_count.is_some_and(|n| {
        n.checked_mul(TRIANGLE_BYTES)
            .and_then(|b| b.checked_add(HEADER_BYTES + 4))
            == Some(bytes.len())
    });
    let looks_ascii = bytes
        .iter()
        .position(|b| !b.is_ascii_whitespace())
        .is_some_and(|start| bytes[start..].starts_with(b"solid"));
    let raw = if exact_binary || (!looks_ascii && binary_count.is_some()) {
        read_binary(bytes, options)?
    } else if looks_ascii {
        read_ascii(bytes, options)?
    } else {
        return Err(MeshError::NotAMesh {
            format: FORMAT,
            reason: "neither an ASCII STL ('solid ...') nor a binary STL (shorter than its 84-byte header)".to_owned(),
        });
    };
    if raw.triangles.is_empty() {
        return Err(MeshError::Empty {
            format: Some(FORMAT),
        });
    }
    let (mesh, warnings) = TriangleMesh::from_raw(raw).map_err(|e| e.with_format(FORMAT))?;
    Ok(LoadedMesh { mesh, warnings })
}

fn binary_triangle_count(bytes: &[u8]) -> Option<usize> {
    let count: [u8; 4] = bytes.get(HEADER_BYTES..HEADER_BYTES + 4)?.try_into().ok()?;
    Some(u32::from_le_bytes(count) as usize)
}

fn read_binary(bytes: &[u8], options: &LoadOptions) -> Result<RawMesh, MeshError> {
    let count = binary_triangle_count(bytes).unwrap_or(0);
    options.check_face_count(FORMAT, count)?;
    let body = &bytes[HEADER_BYTES + 4..];
    let available = body.len() / TRIANGLE_BYTES;
    if available < count {
        return Err(MeshError::Truncated {
            format: FORMAT,
            detail: format!("the header announces {count} triangles, the file holds {available}"),
        });
    }
    let materialise = bytes[..HEADER_BYTES].windows(6).any(|w| w == b"COLOR=");
    let mut raw = RawMesh {
        positions: Vec::with_capacity(count * 3),
        triangles: Vec::with_capacity(count),
        colors: Vec::with_capacity(count),
    };
    for (face, record) in body.chunks_exact(TRIANGLE_BYTES).take(count).enumerate() {
        let float =
            |i: usize| f32::from_le_bytes([record[i], record[i + 1], record[i + 2], record[i + 3]]);
        for corner in 0..3 {
            let offset = 12 + corner * 12;
            let p = Vec3::new(float(offset), float(offset + 4), float(offset + 8));
            if !p.is_finite() {
                return Err(MeshError::NonFinite {
                    format: Some(FORMAT),
                    line: None,
                    vertex: face * 3 + corner,
                });
            }
            raw.positions.push(p);
        }
        let base = (face * 3) as u32;
        raw.triangles.push([base, base + 1, base + 2]);
        let attribute = u16::from_le_bytes([record[48], record[49]]);
        raw.colors.push(attribute_color(attribute, materialise));
    }
    Ok(raw)
}

/// The face colour stored in a binary STL attribute word, if the convention says there is one.
fn attribute_color(attribute: u16, materialise: bool) -> Rgba {
    let channel = |shift: u16| f32::from((attribute >> shift) & 0x1f) / 31.0;
    if materialise {
        // Materialise Magics: bit 15 clear means "this face has its own colour", red in bits 0–4.
        if attribute & 0x8000 == 0 {
            return Rgba::rgb(channel(0), channel(5), channel(10));
        }
    } else if attribute & 0x8000 != 0 {
        // VisCAM / SolidView: bit 15 set means valid, red in bits 10–14.
        return Rgba::rgb(channel(10), channel(5), channel(0));
    }
    DEFAULT_MESH_COLOR
}

fn read_ascii(bytes: &[u8], options: &LoadOptions) -> Result<RawMesh, MeshError> {
    let text = String::from_utf8_lossy(bytes);
    let mut raw = RawMesh::default();
    let mut corners_in_facet = 0usize;
    let mut in_facet = false;
    let mut facet_line = 0usize;
    for (index, line) in text.lines().enumerate() {
        let line_number = index + 1;
        let mut words = line.split_whitespace();
        match words.next() {
            Some("facet") => {
                if in_facet {
                    return Err(parse_error(
                        line_number,
                        "'facet' before the previous facet's 'endfacet'",
                    ));
                }
                in_facet = true;
                corners_in_facet = 0;
                facet_line = line_number;
            }
            Some("vertex") => {
                if !in_facet {
                    return Err(parse_error(line_number, "'vertex' outside a facet"));
                }
                let numbers: Vec<f32> =
                    words
                        .map(|w| w.parse::<f32>())
                        .collect::<Result<_, _>>()
                        .map_err(|_| parse_error(line_number, "a vertex needs three numbers"))?;
                if numbers.len() != 3 {
                    return Err(parse_error(line_number, "a vertex needs three numbers"));
                }
                let p = Vec3::new(numbers[0], numbers[1], numbers[2]);
                if !p.is_finite() {
                    return Err(MeshError::NonFinite {
                        format: Some(FORMAT),
                        line: Some(line_number),
                        vertex: raw.positions.len(),
                    });
                }
                corners_in_facet += 1;
                if corners_in_facet > 3 {
                    return Err(parse_error(
                        line_number,
                        "a facet has more than three vertices",
                    ));
                }
                raw.positions.push(p);
            }
            Some("endfacet") => {
                if !in_facet {
                    return Err(parse_error(
                        line_number,
                        "'endfacet' without a 'facet' before it",
                    ));
                }
                if corners_in_facet != 3 {
                    return Err(MeshError::Parse {
                        format: FORMAT,
                        line: facet_line,
                        message: format!(
                            "facet {} has {corners_in_facet} vertices, expected 3",
                            raw.triangles.len()
                        ),
                    });
                }
                let base = raw.positions.len() as u32 - 3;
                raw.triangles.push([base, base + 1, base + 2]);
                raw.colors.push(DEFAULT_MESH_COLOR);
                in_facet = false;
                options.check_face_count(FORMAT, raw.triangles.len())?;
            }
            _ => {}
        }
    }
    if in_facet {
        return Err(MeshError::Truncated {
            format: FORMAT,
            detail: format!("the facet starting at line {facet_line} has no 'endfacet'"),
        });
    }
    Ok(raw)
}

fn parse_error(line: usize, message: &str) -> MeshError {
    MeshError::Parse {
        format: FORMAT,
        line,
        message: message.to_owned(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetrahedron() -> [[Vec3; 3]; 4] {
        let [a, b, c, d] = [Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z];
        [[a, c, b], [a, b, d], [a, d, c], [b, c, d]]
    }

    fn binary(header: &[u8], attributes: [u16; 4]) -> Vec<u8> {
        let mut bytes = vec![0u8; HEADER_BYTES];
        bytes[..header.len()].copy_from_slice(header);
        bytes.extend_from_slice(&4u32.to_le_bytes());
        for (triangle, attribute) in tetrahedron().iter().zip(attributes) {
            bytes.extend_from_slice(&[0u8; 12]);
            for p in triangle {
                for c in p.to_array() {
                    bytes.extend_from_slice(&c.to_le_bytes());
                }
            }
            bytes.extend_from_slice(&attribute.to_le_bytes());
        }
        bytes
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn binary_stl_welds_corners_and_reads_colours() {
        let red_viscam = 0x8000 | (31 << 10);
        let bytes = binary(b"solid but binary", [red_viscam, 0, 0x8000 | 31, 0]);
        let mesh = load_stl(&bytes, &LoadOptions::default())
            .expect("loads")
            .mesh;
        assert_eq!(mesh.face_count(), 4);
        assert_eq!(mesh.vertex_count(), 4);
        assert_eq!(mesh.forbidden(), &[true, false, false, false]);
        assert!(mesh.signed_volume() > 0.0);
        let materialise = binary(b"COLOR=\x80\x80\x80\xff", [31, 0x8000, 0x8000, 0x8000]);
        let mesh = load_stl(&materialise, &LoadOptions::default())
            .expect("loads")
            .mesh;
        assert_eq!(mesh.forbidden(), &[true, false, false, false]);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn ascii_stl_loads() {
        let mut text = String::from("solid tetra\n");
        for t in tetrahedron() {
            text.push_str("  facet normal 0 0 0\n    outer loop\n");
            for p in t {
                text.push_str(&format!("      vertex {} {} {}\n", p.x, p.y, p.z));
            }
            text.push_str("    endloop\n  endfacet\n");
        }
        text.push_str("endsolid tetra\n");
        let mesh = load_stl(text.as_bytes(), &LoadOptions::default())
            .expect("loads")
            .mesh;
        assert_eq!((mesh.face_count(), mesh.vertex_count()), (4, 4));
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn bad_stl_files_are_explained() {
        let mut truncated = binary(b"", [0; 4]);
        truncated.truncate(truncated.len() - 60);
        let error = load_stl(&truncated, &LoadOptions::default())
            .expect_err("truncated")
            .to_string();
        assert!(
            error.contains("announces 4 triangles, the file holds 2"),
            "{error}"
        );
        let error = load_stl(b"tiny", &LoadOptions::default())
            .expect_err("tiny")
            .to_string();
        assert!(error.contains("not a STL mesh"), "{error}");
        let mut huge = vec![0u8; 84];
        huge[80..84].copy_from_slice(&u32::MAX.to_le_bytes());
        let error = load_stl(&huge, &LoadOptions::default())
            .expect_err("huge")
            .to_string();
        assert!(error.contains("more than the limit"), "{error}");
        let mut nan = binary(b"", [0; 4]);
        nan[84 + 12..84 + 16].copy_from_slice(&f32::NAN.to_le_bytes());
        assert!(matches!(
            load_stl(&nan, &LoadOptions::default()),
            Err(MeshError::NonFinite { vertex: 0, .. })
        ));
        let text = "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nendloop\nendfacet\nendsolid\n";
        let error = load_stl(text.as_bytes(), &LoadOptions::default())
            .expect_err("2 corners")
            .to_string();
        assert!(
            error.contains("STL line 2: facet 0 has 2 vertices"),
            "{error}"
        );
        let text = "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 zero\n";
        let error = load_stl(text.as_bytes(), &LoadOptions::default())
            .expect_err("bad number")
            .to_string();
        assert!(error.contains("STL line 5"), "{error}");
        let text = "solid x\nendfacet\nendsolid\n";
        let error = load_stl(text.as_bytes(), &LoadOptions::default())
            .expect_err("stray endfacet")
            .to_string();
        assert!(error.contains("STL line 2: 'endfacet' without"), "{error}");
        let error = load_stl(b"solid empty\nendsolid\n", &LoadOptions::default())
            .expect_err("empty")
            .to_string();
        assert!(error.contains("no faces"), "{error}");
    }
}
