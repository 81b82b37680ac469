//! A clone and its speech as one binary glTF that any viewer plays.
//!
//! The file is `clone.glb` (written by [`crate::model::glb::glb_bytes`]: one node and mesh per
//! part, metres, targets named in `mesh.extras.targetNames`) plus:
//!
//! - on each moving part, after the six parameter targets, the clone's ARKit targets (Apple's
//!   names) when it has them;
//! - the neutral texture as the skin's base colour (an embedded PNG);
//! - animation 0, `speech`: the six parameters as morph weights, one key per frame (linear
//!   interpolation), the ARKit targets at 0 — the face the project renders;
//! - animation 1, `speech-arkit` (when ARKit weights are given): the same speech as ARKit
//!   weights, the six targets at 0 — for viewers and engines that drive ARKit names.
//!
//! The parameters' weights are the parameters themselves (0 neutral, ±1 one standard deviation),
//! so they go below 0 and above 1; glTF allows any weight.

use serde_json::{json, Value};

use super::arkit::{ArkitRig, N_ARKIT};
use crate::model::glb::glb_bytes;
use crate::model::mesh::MeshSet;
use crate::model::SpeakerClone;
use crate::params::Params;

/// The speech to animate: per frame its time (s), six parameters and optionally ARKit weights.
pub struct Speech<'a> {
    pub times: &'a [f64],
    pub params: &'a [Params],
    pub arkit: Option<&'a [[f64; N_ARKIT]]>,
}

/// The mesh of the animated file: the clone's parts, the six targets then the ARKit ones. Only
/// the skin keeps its texture coordinates (the other parts have no texture in the file).
pub fn combined_mesh(clone: &SpeakerClone, rig: Option<&ArkitRig>) -> MeshSet {
    let mut set = clone.mesh.clone();
    for part in &mut set.parts {
        if part.name != crate::model::clone::SKIN {
            part.uvs.clear();
        }
    }
    if let Some(rig) = rig {
        for part in &mut set.parts {
            if let Some(r) = rig.mesh.part(&part.name) {
                part.targets.extend(r.targets.iter().cloned());
            }
        }
    }
    set
}

struct Glb {
    json: Value,
    bin: Vec<u8>,
}

fn split_glb(bytes: &[u8]) -> Result<Glb, String> {
    let u32_at = |o: usize| -> Result<usize, String> {
        bytes
            .get(o..o + 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
            .ok_or_else(|| "truncated glb".to_string())
    };
    let json_len = u32_at(12)?;
    let json_bytes = bytes
        .get(20..20 + json_len)
        .ok_or_else(|| "truncated glb JSON chunk".to_string())?;
    let json: Value = serde_json::from_slice(json_bytes).map_err(|e| e.to_string())?;
    let bin_start = 20 + json_len;
    let bin_len = u32_at(bin_start)?;
    let bin = bytes
        .get(bin_start + 8..bin_start + 8 + bin_len)
        .ok_or_else(|| "truncated glb BIN chunk".to_string())?
        .to_vec();
    Ok(Glb { json, bin })
}

impl Glb {
    fn push_view(&mut self, data: &[u8]) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let offset = self.bin.len();
        self.bin.extend_from_slice(data);
        let views = self.json["bufferViews"]
            .as_array_mut()
            .expect("glb_bytes writes bufferViews");
        views.push(json!({"buffer": 0, "byteOffset": offset, "byteLength": data.len()}));
        views.len() - 1
    }

    fn push_accessor(&mut self, accessor: Value) -> usize {
        let list = self.json["accessors"]
            .as_array_mut()
            .expect("glb_bytes writes accessors");
        list.push(accessor);
        list.len() - 1
    }

    fn scalars(&mut self, data: &[f32], min_max: bool) -> usize {
        let view = self.push_view(bytemuck::cast_slice(data));
        let mut acc = json!({"bufferView": view, "componentType": 5126, "count": data.len(), "type": "SCALAR"});
        if min_max {
            let lo = data.iter().copied().fold(f32::INFINITY, f32::min);
            let hi = data.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            acc["min"] = json!([lo]);
            acc["max"] = json!([hi]);
        }
        self.push_accessor(acc)
    }

    fn bytes(mut self) -> Result<Vec<u8>, String> {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        self.json["buffers"] = json!([{"byteLength": self.bin.len()}]);
        crate::model::glb::glb_container(&self.json, &self.bin)
    }
}

/// The bytes of the animated `.glb` of `speech` on `clone` (see the module documentation).
pub fn animated_glb(
    clone: &SpeakerClone,
    rig: Option<&ArkitRig>,
    speech: &Speech,
) -> Result<Vec<u8>, String> {
    let n = speech.times.len();
    if n == 0 || speech.params.len() != n || speech.arkit.is_some_and(|w| w.len() != n) {
        return Err(format!(
            "the speech has {n} times, {} parameter frames and {} ARKit frames; they must agree and not be empty",
            speech.params.len(),
            speech.arkit.map_or(0, <[_]>::len)
        ));
    }
    let set = combined_mesh(clone, rig);
    let mut glb = split_glb(&glb_bytes(&set)?)?;
    glb.json["asset"]["extras"] = json!({"speaker": clone.file.name});

    // The neutral texture on the skin.
    let mut png = Vec::new();
    clone
        .textures
        .neutral
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| format!("encoding the neutral texture: {e}"))?;
    let view = glb.push_view(&png);
    glb.json["images"] = json!([{"bufferView": view, "mimeType": "image/png", "name": "neutral"}]);
    glb.json["samplers"] =
        json!([{"magFilter": 9729, "minFilter": 9987, "wrapS": 33071, "wrapT": 33071}]);
    glb.json["textures"] = json!([{"sampler": 0, "source": 0}]);
    if let Some(skin) = set
        .parts
        .iter()
        .position(|p| p.name == crate::model::clone::SKIN)
    {
        let pbr = &mut glb.json["materials"][skin]["pbrMetallicRoughness"];
        pbr["baseColorTexture"] = json!({"index": 0});
        pbr["baseColorFactor"] = json!([1.0, 1.0, 1.0, 1.0]);
    }

    let times: Vec<f32> = speech.times.iter().map(|&t| t as f32).collect();
    let input = glb.scalars(&times, true);
    let mut clips = vec![("speech", false)];
    if speech.arkit.is_some() && rig.is_some() {
        clips.push(("speech-arkit", true));
    }
    let mut animations = Vec::new();
    for (name, arkit_clip) in clips {
        let mut samplers = Vec::new();
        let mut channels = Vec::new();
        for (node, part) in set.parts.iter().enumerate() {
            if part.targets.is_empty() {
                continue;
            }
            let mut out = Vec::with_capacity(n * part.targets.len());
            for k in 0..n {
                for t in &part.targets {
                    let w = match (
                        crate::params::Param::from_name(&t.name),
                        super::arkit::index_of(&t.name),
                    ) {
                        (Some(p), _) if !arkit_clip => speech.params[k][p.index()],
                        (None, Some(i)) if arkit_clip => speech.arkit.map_or(0.0, |w| w[k][i]),
                        _ => 0.0,
                    };
                    out.push(w as f32);
                }
            }
            let output = glb.scalars(&out, false);
            samplers.push(json!({"input": input, "output": output, "interpolation": "LINEAR"}));
            channels.push(
                json!({"sampler": samplers.len() - 1, "target": {"node": node, "path": "weights"}}),
            );
        }
        animations.push(json!({"name": name, "samplers": samplers, "channels": channels}));
    }
    glb.json["animations"] = json!(animations);
    glb.bytes()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::N_PARAMS;

    #[test]
    fn the_animation_reads_back_with_the_gltf_crate() {
        use crate::model::test_clone::{test_clone_mesh, test_clone_textures, test_speaker_file};
        let clone = SpeakerClone {
            dir: std::path::PathBuf::from("test"),
            file: test_speaker_file(),
            mesh: test_clone_mesh(),
            textures: test_clone_textures(),
        };
        let times = [0.0, 0.02, 0.04];
        let params = [
            [0.0; N_PARAMS],
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [2.0, 0.0, -1.0, 0.0, 0.0, 0.0],
        ];
        let bytes = animated_glb(
            &clone,
            None,
            &Speech {
                times: &times,
                params: &params,
                arkit: None,
            },
        )
        .unwrap();
        let (doc, buffers, images) = gltf::import_slice(&bytes).unwrap();
        assert_eq!(images.len(), 1);
        let anim = doc.animations().next().unwrap();
        assert_eq!(anim.name(), Some("speech"));
        let skin_node = doc.nodes().position(|n| n.name() == Some("skin")).unwrap();
        let ch = anim
            .channels()
            .find(|c| c.target().node().index() == skin_node)
            .unwrap();
        let reader = ch.reader(|b| Some(&buffers[b.index()].0));
        let inputs: Vec<f32> = reader.read_inputs().unwrap().collect();
        assert_eq!(inputs, [0.0, 0.02, 0.04]);
        let gltf::animation::util::ReadOutputs::MorphTargetWeights(w) =
            reader.read_outputs().unwrap()
        else {
            panic!("weights expected");
        };
        let w: Vec<f32> = w.into_f32().collect();
        assert_eq!(w.len(), 3 * N_PARAMS);
        assert_eq!(&w[12..18], &[2.0, 0.0, -1.0, 0.0, 0.0, 0.0]);
    }
}
