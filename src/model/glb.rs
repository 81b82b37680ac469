//! Reading and writing the project's binary glTF 2.0 files (`.glb`).
//!
//! glTF is in metres; the library works in millimetres, so positions and morph deltas are scaled
//! at this boundary and nowhere else. Each [`Part`] becomes one node with one mesh of one
//! triangle primitive; its morph targets are named in the mesh's `extras.targetNames`, the
//! convention most viewers read.

use std::path::{Path, PathBuf};

use serde_json::{json, Value};

use super::mesh::{MeshSet, MorphTarget, Part};

const MM_PER_M: f32 = 1000.0;

/// What can go wrong reading or writing a `.glb`.
#[derive(Debug, thiserror::Error)]
pub enum GlbError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write {path}: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path} is not a glTF 2.0 file: {reason}")]
    NotGltf { path: PathBuf, reason: String },
    #[error("{path}: {what}")]
    Invalid { path: PathBuf, what: String },
}

/// Reads every mesh node of a `.glb` (or `.gltf` with embedded/adjacent buffers).
pub fn read_glb(path: &Path) -> Result<MeshSet, GlbError> {
    let bytes = std::fs::read(path).map_err(|source| GlbError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    read_glb_bytes(&bytes, path)
}

/// As [`read_glb`], from bytes; `path` only names the file in errors.
pub fn read_glb_bytes(bytes: &[u8], path: &Path) -> Result<MeshSet, GlbError> {
    let not_gltf = |reason: String| GlbError::NotGltf {
        path: path.to_path_buf(),
        reason,
    };
    let invalid = |what: String| GlbError::Invalid {
        path: path.to_path_buf(),
        what,
    };
    let (doc, buffers, _images) = gltf::import_slice(bytes).map_err(|e| not_gltf(e.to_string()))?;
    let mut parts = Vec::new();
    for node in doc.nodes() {
        let Some(mesh) = node.mesh() else { continue };
        let target_names: Vec<String> = mesh
            .extras()
            .as_ref()
            .and_then(|raw| serde_json::from_str::<Value>(raw.get()).ok())
            .and_then(|v| v.get("targetNames").cloned())
            .and_then(|v| serde_json::from_value(v).ok())
            .unwrap_or_default();
        let mesh_name = mesh
            .name()
            .or(node.name())
            .map(str::to_string)
            .unwrap_or_else(|| format!("mesh{}", mesh.index()));
        let many = mesh.primitives().len() > 1;
        for prim in mesh.primitives() {
            let name = if many {
                format!("{mesh_name}.{}", prim.index())
            } else {
                mesh_name.clone()
            };
            if prim.mode() != gltf::mesh::Mode::Triangles {
                return Err(invalid(format!(
                    "primitive `{name}` is {:?}, expected a triangle list",
                    prim.mode()
                )));
            }
            let reader = prim.reader(|b| buffers.get(b.index()).map(|d| &d.0[..]));
            let positions: Vec<[f32; 3]> = reader
                .read_positions()
                .ok_or_else(|| invalid(format!("primitive `{name}` has no POSITION")))?
                .map(|p| [p[0] * MM_PER_M, p[1] * MM_PER_M, p[2] * MM_PER_M])
                .collect();
            let normals: Vec<[f32; 3]> = reader
                .read_normals()
                .map(|n| n.collect())
                .unwrap_or_default();
            let uvs: Vec<[f32; 2]> = reader
                .read_tex_coords(0)
                .map(|t| t.into_f32().collect())
                .unwrap_or_default();
            let indices: Vec<u32> = match reader.read_indices() {
                Some(i) => i.into_u32().collect(),
                None => (0..positions.len() as u32).collect(),
            };
            if let Some(bad) = indices.iter().find(|&&i| i as usize >= positions.len()) {
                return Err(invalid(format!(
                    "primitive `{name}` indexes vertex {bad} of {}",
                    positions.len()
                )));
            }
            let mut targets = Vec::new();
            for (k, (pos, _, _)) in reader.read_morph_targets().enumerate() {
                let deltas: Vec<[f32; 3]> = match pos {
                    Some(p) => p
                        .map(|d| [d[0] * MM_PER_M, d[1] * MM_PER_M, d[2] * MM_PER_M])
                        .collect(),
                    None => vec![[0.0; 3]; positions.len()],
                };
                if deltas.len() != positions.len() {
                    return Err(invalid(format!(
                        "morph target {k} of `{name}` has {} deltas for {} vertices",
                        deltas.len(),
                        positions.len()
                    )));
                }
                let tname = target_names
                    .get(k)
                    .cloned()
                    .unwrap_or_else(|| format!("target{k}"));
                targets.push(MorphTarget {
                    name: tname,
                    deltas,
                });
            }
            let base_color = prim.material().pbr_metallic_roughness().base_color_factor();
            parts.push(Part {
                name,
                positions,
                normals,
                uvs,
                indices,
                targets,
                base_color,
            });
        }
    }
    if parts.is_empty() {
        return Err(invalid("holds no triangle mesh".to_string()));
    }
    Ok(MeshSet { parts })
}

/// Writes the parts as a binary glTF 2.0 file (metres), one node per part.
pub fn write_glb(set: &MeshSet, path: &Path) -> Result<(), GlbError> {
    let bytes = glb_bytes(set).map_err(|what| GlbError::Invalid {
        path: path.to_path_buf(),
        what,
    })?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| GlbError::Write {
            path: path.to_path_buf(),
            source,
        })?;
    }
    std::fs::write(path, bytes).map_err(|source| GlbError::Write {
        path: path.to_path_buf(),
        source,
    })
}

struct Builder {
    bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Builder {
    fn push_view(&mut self, data: &[u8], target: Option<u32>) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let offset = self.bin.len();
        self.bin.extend_from_slice(data);
        let mut view = json!({"buffer": 0, "byteOffset": offset, "byteLength": data.len()});
        if let Some(t) = target {
            view["target"] = json!(t);
        }
        self.views.push(view);
        self.views.len() - 1
    }

    fn vec3(&mut self, data: &[[f32; 3]], scale: f32, min_max: bool) -> usize {
        let scaled: Vec<[f32; 3]> = data
            .iter()
            .map(|v| [v[0] * scale, v[1] * scale, v[2] * scale])
            .collect();
        let view = self.push_view(bytemuck::cast_slice(&scaled), Some(34962));
        let mut acc =
            json!({"bufferView": view, "componentType": 5126, "count": data.len(), "type": "VEC3"});
        if min_max {
            let (lo, hi) = super::mesh::bounds_of(&scaled).unwrap_or(([0.0; 3], [0.0; 3]));
            acc["min"] = json!(lo);
            acc["max"] = json!(hi);
        }
        self.accessors.push(acc);
        self.accessors.len() - 1
    }

    /// A morph-target delta accessor: sparse (indices + values of the non-zero deltas, the rest
    /// implicitly zero) when fewer than half the vertices move, which keeps local targets small.
    fn deltas(&mut self, data: &[[f32; 3]], scale: f32) -> usize {
        let moved: Vec<u32> = (0..data.len() as u32)
            .filter(|&i| data[i as usize] != [0.0; 3])
            .collect();
        if moved.is_empty() || moved.len() * 2 >= data.len() {
            return self.vec3(data, scale, true);
        }
        let values: Vec<[f32; 3]> = moved
            .iter()
            .map(|&i| {
                let v = data[i as usize];
                [v[0] * scale, v[1] * scale, v[2] * scale]
            })
            .collect();
        // min/max cover the whole (implicitly zero-filled) accessor, as glTF requires.
        let mut lo = [0.0f32; 3];
        let mut hi = [0.0f32; 3];
        for v in &values {
            for k in 0..3 {
                lo[k] = lo[k].min(v[k]);
                hi[k] = hi[k].max(v[k]);
            }
        }
        let iv = self.push_view(bytemuck::cast_slice(&moved), None);
        let vv = self.push_view(bytemuck::cast_slice(&values), None);
        self.accessors.push(json!({
            "componentType": 5126, "count": data.len(), "type": "VEC3", "min": lo, "max": hi,
            "sparse": {"count": moved.len(), "indices": {"bufferView": iv, "componentType": 5125},
                       "values": {"bufferView": vv}}
        }));
        self.accessors.len() - 1
    }
}

/// The bytes of a `.glb` holding the parts; an error says which part is inconsistent.
pub fn glb_bytes(set: &MeshSet) -> Result<Vec<u8>, String> {
    let mut b = Builder {
        bin: Vec::new(),
        views: Vec::new(),
        accessors: Vec::new(),
    };
    let mut meshes = Vec::new();
    let mut nodes = Vec::new();
    let mut materials = Vec::new();
    for part in &set.parts {
        let n = part.positions.len();
        if n == 0 || part.indices.is_empty() {
            return Err(format!("part `{}` is empty", part.name));
        }
        if !part.normals.is_empty() && part.normals.len() != n {
            return Err(format!(
                "part `{}`: {} normals for {n} vertices",
                part.name,
                part.normals.len()
            ));
        }
        if !part.uvs.is_empty() && part.uvs.len() != n {
            return Err(format!(
                "part `{}`: {} UVs for {n} vertices",
                part.name,
                part.uvs.len()
            ));
        }
        if let Some(t) = part.targets.iter().find(|t| t.deltas.len() != n) {
            return Err(format!(
                "part `{}`: target `{}` has {} deltas for {n} vertices",
                part.name,
                t.name,
                t.deltas.len()
            ));
        }
        let normals = if part.normals.is_empty() {
            Part::compute_normals(&part.positions, &part.indices)
        } else {
            part.normals.clone()
        };
        let pos = b.vec3(&part.positions, 1.0 / MM_PER_M, true);
        let nor = b.vec3(&normals, 1.0, false);
        let mut attributes = json!({"POSITION": pos, "NORMAL": nor});
        if !part.uvs.is_empty() {
            let view = b.push_view(bytemuck::cast_slice(&part.uvs), Some(34962));
            b.accessors.push(
                json!({"bufferView": view, "componentType": 5126, "count": n, "type": "VEC2"}),
            );
            attributes["TEXCOORD_0"] = json!(b.accessors.len() - 1);
        }
        let view = b.push_view(bytemuck::cast_slice(&part.indices), Some(34963));
        b.accessors.push(json!({"bufferView": view, "componentType": 5125, "count": part.indices.len(), "type": "SCALAR"}));
        let indices = b.accessors.len() - 1;
        let targets: Vec<Value> = part
            .targets
            .iter()
            .map(|t| json!({"POSITION": b.deltas(&t.deltas, 1.0 / MM_PER_M)}))
            .collect();
        materials.push(json!({
            "name": part.name,
            "pbrMetallicRoughness": {"baseColorFactor": part.base_color, "metallicFactor": 0.0, "roughnessFactor": 0.6}
        }));
        let mut prim = json!({"attributes": attributes, "indices": indices, "mode": 4, "material": materials.len() - 1});
        let mut mesh = json!({"name": part.name});
        if !targets.is_empty() {
            prim["targets"] = json!(targets);
            mesh["weights"] = json!(vec![0.0; part.targets.len()]);
            mesh["extras"] = json!({"targetNames": part.targets.iter().map(|t| t.name.clone()).collect::<Vec<_>>()});
        }
        mesh["primitives"] = json!([prim]);
        meshes.push(mesh);
        nodes.push(json!({"name": part.name, "mesh": meshes.len() - 1}));
    }
    while !b.bin.len().is_multiple_of(4) {
        b.bin.push(0);
    }
    let doc = json!({
        "asset": {"version": "2.0", "generator": concat!("talkinghead ", env!("CARGO_PKG_VERSION"))},
        "scene": 0,
        "scenes": [{"nodes": (0..nodes.len()).collect::<Vec<_>>()}],
        "nodes": nodes,
        "meshes": meshes,
        "materials": materials,
        "buffers": [{"byteLength": b.bin.len()}],
        "bufferViews": b.views,
        "accessors": b.accessors,
    });
    glb_container(&doc, &b.bin)
}

/// A binary glTF container: the 12-byte header, the JSON chunk (padded with spaces) and the
/// binary chunk (`bin`, whose length must already be a multiple of 4).
pub fn glb_container(doc: &serde_json::Value, bin: &[u8]) -> Result<Vec<u8>, String> {
    debug_assert!(bin.len().is_multiple_of(4));
    let mut json_bytes = serde_json::to_vec(doc).map_err(|e| e.to_string())?;
    while !json_bytes.len().is_multiple_of(4) {
        json_bytes.push(b' ');
    }
    let total = 12 + 8 + json_bytes.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json_bytes.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json_bytes);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(bin);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad() -> MeshSet {
        MeshSet {
            parts: vec![Part {
                name: "skin".into(),
                positions: vec![
                    [0.0, 0.0, 0.0],
                    [10.0, 0.0, 0.0],
                    [10.0, 10.0, 0.0],
                    [0.0, 10.0, 5.0],
                ],
                normals: vec![],
                uvs: vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]],
                indices: vec![0, 1, 2, 0, 2, 3],
                targets: vec![MorphTarget {
                    name: "jaw_open".into(),
                    deltas: vec![[0.0, -1.0, 0.0], [0.0; 3], [0.0; 3], [0.5, 0.0, 0.0]],
                }],
                base_color: [0.8, 0.6, 0.5, 1.0],
            }],
        }
    }

    #[test]
    fn round_trip_in_millimetres() {
        let set = quad();
        let bytes = glb_bytes(&set).unwrap();
        let back = read_glb_bytes(&bytes, Path::new("mem.glb")).unwrap();
        let (a, b) = (&set.parts[0], &back.parts[0]);
        assert_eq!(b.name, "skin");
        assert_eq!(b.indices, a.indices);
        assert_eq!(b.uvs, a.uvs);
        assert_eq!(b.targets[0].name, "jaw_open");
        for (p, q) in a.positions.iter().zip(&b.positions) {
            for k in 0..3 {
                assert!((p[k] - q[k]).abs() < 1e-4);
            }
        }
        assert!((b.targets[0].deltas[0][1] + 1.0).abs() < 1e-4);
        assert_eq!(b.normals.len(), 4);
    }

    #[test]
    fn sparse_targets_round_trip() {
        let mut set = quad();
        // One vertex of four moves: stored sparse; read back dense with zeros elsewhere.
        set.parts[0].targets[0].deltas = vec![[0.0; 3], [0.0; 3], [0.0, 2.0, -1.0], [0.0; 3]];
        let bytes = glb_bytes(&set).unwrap();
        let json_len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
        let doc = std::str::from_utf8(&bytes[20..20 + json_len]).unwrap();
        assert!(doc.contains("\"sparse\""), "{doc}");
        let back = read_glb_bytes(&bytes, Path::new("mem.glb")).unwrap();
        let d = &back.parts[0].targets[0].deltas;
        assert_eq!(d.len(), 4);
        assert!((d[2][1] - 2.0).abs() < 1e-4 && (d[2][2] + 1.0).abs() < 1e-4);
        assert_eq!(d[0], [0.0; 3]);
        assert_eq!(d[3], [0.0; 3]);
    }

    #[test]
    fn garbage_is_not_gltf() {
        let err = read_glb_bytes(b"hello", Path::new("x.glb")).unwrap_err();
        assert!(matches!(err, GlbError::NotGltf { .. }), "{err}");
    }
}
