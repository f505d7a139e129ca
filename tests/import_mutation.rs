//! A bounded mutation test of the glTF importer (no input panics the importer; the coverage-guided fuzzer
//! is `fuzz/`, which CI also runs for a minute). Every sample scene, as glTF text and as a GLB
//! with a binary chunk, is mutated thousands of times, deterministically: structurally in its
//! JSON (numbers made huge, negative, fractional or of the wrong type; members deleted; indices
//! pointed at themselves), in the bytes of its binary chunk and its GLB header, and as raw
//! text. Every mutant must load to a valid scene or fail with a one-line error; none may panic,
//! hang or allocate by an untrusted count (the process's peak memory is checked at the end).

mod common;

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::{Duration, Instant};

use serde_json::Value;
use trirad::brdf::max_glossy_albedo;
use trirad::pipeline::{render_scene, RenderSettings};
use trirad::sampling::Rng;
use trirad::scene::{load_slice, samples, Scene};
use trirad::solver::{Quality, Silent, SolverParams};

const MUTANTS_PER_SEED: usize = 400;

fn pick(rng: &mut Rng, n: usize) -> usize {
    (rng.next_u32() as usize) % n.max(1)
}

fn base64_decode(s: &str) -> Option<Vec<u8>> {
    let value = |c: u8| match c {
        b'A'..=b'Z' => Some(c - b'A'),
        b'a'..=b'z' => Some(c - b'a' + 26),
        b'0'..=b'9' => Some(c - b'0' + 52),
        b'+' => Some(62),
        b'/' => Some(63),
        _ => None,
    };
    let mut out = Vec::new();
    let (mut acc, mut bits) = (0u32, 0);
    for c in s.bytes().filter(|&c| c != b'=') {
        acc = acc << 6 | u32::from(value(c)?);
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
        }
    }
    Some(out)
}

/// The binary buffer of a sample, from its data URI.
fn sample_bin(doc: &Value) -> Vec<u8> {
    let uri = doc["buffers"][0]["uri"].as_str().unwrap_or_default();
    uri.split_once("base64,").and_then(|(_, b)| base64_decode(b)).expect("sample has a data URI")
}

/// The GLB form of a document with `bin` as its binary chunk (and no buffer URI).
fn to_glb(doc: &Value, bin: &[u8]) -> Vec<u8> {
    let mut doc = doc.clone();
    if let Some(b) = doc.pointer_mut("/buffers/0").and_then(Value::as_object_mut) {
        b.remove("uri");
    }
    common::glb(&serde_json::to_vec(&doc).expect("serialises"), bin)
}

/// A random value in the document: its path from the root.
fn random_path(rng: &mut Rng, doc: &Value) -> Vec<PathStep> {
    let mut path = Vec::new();
    let mut at = doc;
    // Walk down, stopping at random or at a leaf.
    while path.len() < 8 && pick(rng, 5) != 0 {
        let step = match at {
            Value::Object(m) if !m.is_empty() => {
                let key = m.keys().nth(pick(rng, m.len())).cloned().unwrap_or_default();
                PathStep::Key(key)
            }
            Value::Array(a) if !a.is_empty() => PathStep::Index(pick(rng, a.len())),
            _ => break,
        };
        at = match &step {
            PathStep::Key(k) => &at[k.as_str()],
            PathStep::Index(i) => &at[*i],
        };
        path.push(step);
    }
    path
}

#[derive(Clone, Debug)]
enum PathStep {
    Key(String),
    Index(usize),
}

fn at_path<'a>(doc: &'a mut Value, path: &[PathStep]) -> &'a mut Value {
    path.iter().fold(doc, |v, s| match s {
        PathStep::Key(k) => &mut v[k.as_str()],
        PathStep::Index(i) => &mut v[*i],
    })
}

/// Values that break assumptions: past u32, negative, fractional, huge, of the wrong type.
fn hostile_value(rng: &mut Rng, doc: &Value) -> Value {
    match pick(rng, 14) {
        0 => Value::from(u64::from(u32::MAX) + 1),
        1 => Value::from(-1),
        2 => Value::from(0),
        3 => Value::from(1e300),
        4 => Value::from(-1e-300),
        5 => Value::from(0.5),
        6 => Value::from(1u64 << 40),
        7 => Value::Null,
        8 => Value::from("x"),
        9 => Value::Array(vec![]),
        10 => Value::Object(Default::default()),
        11 => Value::from(pick(rng, 8) as u64),
        12 => Value::from(1e6 * rng.next_f32() as f64),
        // Another value of the document, anywhere: a cross-wired reference.
        _ => {
            let p = random_path(rng, doc);
            let mut d = doc.clone();
            at_path(&mut d, &p).clone()
        }
    }
}

fn mutate_json(rng: &mut Rng, doc: &Value) -> Value {
    let mut d = doc.clone();
    for _ in 0..1 + pick(rng, 3) {
        match pick(rng, 6) {
            // A node that is its own child, or a two-node cycle.
            0 => {
                let n = d.get("nodes").and_then(Value::as_array).map_or(0, Vec::len);
                let (a, b) = (pick(rng, n), pick(rng, n));
                for (from, to) in [(a, b), (b, a)] {
                    if let Some(node) =
                        d.pointer_mut(&format!("/nodes/{from}")).and_then(Value::as_object_mut)
                    {
                        node.insert("children".into(), Value::from(vec![to as u64]));
                    }
                }
            }
            // Delete a member or element.
            1 => {
                let p = random_path(rng, &d);
                if let Some((last, parent)) = p.split_last() {
                    match (at_path(&mut d, parent), last) {
                        (Value::Object(m), PathStep::Key(k)) => {
                            m.remove(k);
                        }
                        (Value::Array(a), PathStep::Index(i)) if *i < a.len() => {
                            a.remove(*i);
                        }
                        _ => {}
                    }
                }
            }
            // Counts and lengths far past the buffers.
            2 => {
                let (arr, key) =
                    [("accessors", "count"), ("bufferViews", "byteLength"), ("buffers", "byteLength")]
                        [pick(rng, 3)];
                let n = d.get(arr).and_then(Value::as_array).map_or(0, Vec::len);
                let i = pick(rng, n);
                let big = [1u64 << 31, u64::from(u32::MAX), 1 << 40, 7][pick(rng, 4)];
                if let Some(item) = d.pointer_mut(&format!("/{arr}/{i}")).and_then(Value::as_object_mut) {
                    item.insert(key.into(), Value::from(big));
                }
            }
            // Any value replaced by a hostile one.
            _ => {
                let p = random_path(rng, &d);
                let v = hostile_value(rng, &d);
                *at_path(&mut d, &p) = v;
            }
        }
    }
    d
}

fn mutate_bytes(rng: &mut Rng, bytes: &[u8], protect_header: bool) -> Vec<u8> {
    let mut b = bytes.to_vec();
    for _ in 0..1 + pick(rng, 4) {
        if b.is_empty() {
            break;
        }
        let lo = if protect_header { 20.min(b.len() - 1) } else { 0 };
        let at = lo + pick(rng, b.len() - lo);
        match pick(rng, 6) {
            0 => b[at] ^= 1 << pick(rng, 8),
            1 => b[at] = [0, 0xff, 0x7f, 0x80][pick(rng, 4)],
            // A float made NaN or infinite (little-endian, aligned down).
            2 => {
                let a = at & !3;
                if a + 4 <= b.len() {
                    let v = [f32::NAN, f32::INFINITY, -f32::INFINITY, 1e38][pick(rng, 4)];
                    b[a..a + 4].copy_from_slice(&v.to_le_bytes());
                }
            }
            3 => b.truncate(at),
            4 => {
                b.remove(at);
            }
            _ => b.insert(at, pick(rng, 256) as u8),
        }
    }
    b
}

/// A loaded scene must satisfy what the solver assumes of it.
fn check_valid(scene: &Scene) -> Result<(), String> {
    for (n, p) in scene.polygons.iter().enumerate() {
        if !p.corners().iter().all(|c| c.is_finite())
            || !p.emission.is_finite()
            || p.emission.min_channel() < 0.0
        {
            return Err(format!("polygon {n} not finite or negative emission"));
        }
        if scene.materials.get(p.material.0 as usize).is_none() {
            return Err(format!("polygon {n} names a missing material"));
        }
    }
    for m in &scene.materials {
        let a = max_glossy_albedo(m.exponent.max(1.0), m.theta_bound);
        let total = m.diffuse.max_channel() + m.specular.max_channel() * if m.is_glossy() { a } else { 0.0 };
        if m.diffuse.min_channel() < 0.0 || m.specular.min_channel() < 0.0 || total > 1.0 + 1e-4 {
            return Err(format!("material {:?} reflects {total}", m.name));
        }
    }
    let c = &scene.camera;
    if !(c.position.is_finite() && c.forward.is_finite() && c.yfov > 0.0 && c.yfov < std::f32::consts::PI) {
        return Err(format!("camera {c:?}"));
    }
    Ok(())
}

#[test]
fn mutated_sample_scenes_load_or_fail_with_one_line_and_never_panic() {
    let mut rng = Rng::new(0x5eed_1e55);
    let (mut loaded, mut failed, mut rendered) = (0usize, 0usize, 0usize);
    let mut problems: Vec<String> = Vec::new();
    let mut slowest = (Duration::ZERO, String::new());
    let mut kinds = std::collections::BTreeMap::<String, usize>::new();
    let started = Instant::now();
    for name in samples::names() {
        let text = samples::get(name).expect("sample");
        let doc: Value = serde_json::from_slice(text).expect("sample is JSON");
        let bin = sample_bin(&doc);
        let glb_bytes = to_glb(&doc, &bin);
        assert!(load_slice(&glb_bytes).is_ok(), "{name}: the GLB form of the sample loads");
        for m in 0..MUTANTS_PER_SEED {
            let (what, bytes) = match m % 5 {
                0 | 1 => ("json", serde_json::to_vec(&mutate_json(&mut rng, &doc)).expect("serialises")),
                2 => ("glb-json", to_glb(&mutate_json(&mut rng, &doc), &bin)),
                3 => ("glb-bytes", mutate_bytes(&mut rng, &glb_bytes, m % 10 != 3)),
                _ => ("text", mutate_bytes(&mut rng, text, false)),
            };
            let label = format!("{name} mutant {m} ({what})");
            let t0 = Instant::now();
            let result = catch_unwind(AssertUnwindSafe(|| load_slice(&bytes)));
            let dt = t0.elapsed();
            if dt > slowest.0 {
                slowest = (dt, label.clone());
            }
            match result {
                Err(_) => problems.push(format!("{label}: panicked")),
                Ok(Ok(scene)) => {
                    loaded += 1;
                    if let Err(e) = check_valid(&scene) {
                        problems.push(format!("{label}: loaded an invalid scene: {e}"));
                    } else if loaded % 16 == 0 {
                        // Some loaded mutants are solved too: the solver must take any valid scene.
                        let st = RenderSettings {
                            width: 8,
                            height: 8,
                            params: SolverParams { max_triples: 200_000, ..Quality::Draft.params() },
                            ..RenderSettings::default()
                        };
                        match catch_unwind(AssertUnwindSafe(|| render_scene(&scene, &st, &Silent))) {
                            Err(_) => problems.push(format!("{label}: the solver panicked")),
                            Ok(Ok(out)) if out.image.pixels.iter().any(|p| !p.is_finite()) => {
                                problems.push(format!("{label}: non-finite pixel"))
                            }
                            Ok(_) => rendered += 1,
                        }
                    }
                }
                Ok(Err(e)) => {
                    failed += 1;
                    let msg = e.to_string();
                    if msg.is_empty() || msg.contains('\n') || msg.len() > 400 {
                        problems.push(format!("{label}: error is not one line: {msg:?}"));
                    }
                    // The kind of error: the message with numbers and names blanked, cut short.
                    let mut kind: String =
                        msg.chars().map(|c| if c.is_ascii_digit() { '#' } else { c }).collect();
                    kind = kind.split('"').enumerate().filter(|(k, _)| k % 2 == 0).map(|(_, p)| p).collect();
                    kind.truncate(kind.char_indices().nth(70).map_or(kind.len(), |(k, _)| k));
                    *kinds.entry(kind).or_default() += 1;
                }
            }
        }
    }
    let peak = common::peak_rss_mb().expect("Linux /proc/self/status has VmHWM");
    eprintln!(
        "{} mutants in {:.1} s: {loaded} loaded ({rendered} of them solved), {failed} refused; slowest {:?} ({}); \
         peak RSS {peak:.0} MB",
        samples::names().len() * MUTANTS_PER_SEED,
        started.elapsed().as_secs_f64(),
        slowest.0,
        slowest.1
    );
    let mut common: Vec<_> = kinds.into_iter().collect();
    common.sort_by_key(|(_, n)| std::cmp::Reverse(*n));
    for (kind, n) in common.iter().take(20) {
        eprintln!("  {n:5} {kind}");
    }
    assert!(problems.is_empty(), "{} problems:\n{}", problems.len(), problems.join("\n"));
    assert!(
        loaded > 100 && failed > 1000,
        "the mutants exercise both paths: {loaded} loaded, {failed} refused"
    );
    assert!(
        slowest.0 < Duration::from_secs(2),
        "no mutant takes long to load: {:?} ({})",
        slowest.0,
        slowest.1
    );
    assert!(peak < 1000.0, "peak RSS {peak:.0} MB: no allocation sized by an untrusted count");
}

/// The first crash `fuzz/` found: gltf-json's validator indexed the accessor a primitive's
/// POSITION names before checking it exists, and panicked.
#[test]
fn a_position_naming_a_missing_accessor_is_an_error_not_a_panic() {
    let mut doc: Value =
        serde_json::from_slice(samples::get("fig6-parallel").expect("sample")).expect("JSON");
    doc["accessors"] = Value::Array(vec![]);
    let bytes = serde_json::to_vec(&doc).expect("serialises");
    let result = catch_unwind(AssertUnwindSafe(|| load_slice(&bytes)));
    match result {
        Ok(Err(e)) => {
            let msg = e.to_string();
            assert!(msg.contains("meshes[0].primitives[0] names accessor"), "{msg}");
        }
        Ok(Ok(_)) => panic!("a document with no accessors loaded"),
        Err(_) => panic!("the importer panicked"),
    }
}

/// The second crash `fuzz/` found: the JSON parser quotes the offending value in its message,
/// and a document's strings can be megabytes long. Messages stay one short line.
#[test]
fn errors_quoting_a_huge_string_stay_short() {
    let mut doc: Value =
        serde_json::from_slice(samples::get("fig6-parallel").expect("sample")).expect("JSON");
    let huge = "A".repeat(100_000);
    // A string where a node belongs (the parser's message), and a huge material name in ours.
    let mut wrong_type = doc.clone();
    wrong_type["nodes"][0] = Value::from(huge.clone());
    doc["materials"][0]["name"] = Value::from(huge);
    doc["materials"][0]["pbrMetallicRoughness"]["metallicFactor"] = Value::from(2.0);
    for (what, d) in [("wrong type", wrong_type), ("long name", doc)] {
        let bytes = serde_json::to_vec(&d).expect("serialises");
        let msg = load_slice(&bytes).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(
            !msg.is_empty() && msg.chars().count() <= 400 && !msg.contains('\n'),
            "{what}: {} chars",
            msg.len()
        );
        eprintln!("{what}: {msg}");
    }
}
