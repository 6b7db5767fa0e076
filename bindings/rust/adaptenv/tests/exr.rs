//! EnvMap::load_exr (feature `exr`: `cargo test --features adaptenv/exr`).
#![cfg(feature = "exr")]

use adaptenv::{EnvMap, EnvMapOptions, Image, Importance, Sampler, Status};

/// A minimal uncompressed scanline OpenEXR file: float channels B, G, R.
fn write_exr(path: &std::path::Path, rgb: &[f32], w: u32, h: u32) {
    fn attr(out: &mut Vec<u8>, name: &str, typ: &str, data: &[u8]) {
        out.extend_from_slice(name.as_bytes());
        out.push(0);
        out.extend_from_slice(typ.as_bytes());
        out.push(0);
        out.extend_from_slice(&(data.len() as i32).to_le_bytes());
        out.extend_from_slice(data);
    }
    let mut chans = Vec::new();
    for c in ["B", "G", "R"] {
        chans.extend_from_slice(c.as_bytes());
        chans.push(0);
        chans.extend_from_slice(&2i32.to_le_bytes()); // FLOAT
        chans.extend_from_slice(&[0, 0, 0, 0]); // pLinear, reserved
        chans.extend_from_slice(&1i32.to_le_bytes());
        chans.extend_from_slice(&1i32.to_le_bytes());
    }
    chans.push(0);
    let bx: Vec<u8> = [0i32, 0, w as i32 - 1, h as i32 - 1].iter().flat_map(|v| v.to_le_bytes()).collect();
    let mut f = vec![0x76, 0x2f, 0x31, 0x01];
    f.extend_from_slice(&2i32.to_le_bytes());
    attr(&mut f, "channels", "chlist", &chans);
    attr(&mut f, "compression", "compression", &[0]);
    attr(&mut f, "dataWindow", "box2i", &bx);
    attr(&mut f, "displayWindow", "box2i", &bx);
    attr(&mut f, "lineOrder", "lineOrder", &[0]);
    attr(&mut f, "pixelAspectRatio", "float", &1.0f32.to_le_bytes());
    attr(&mut f, "screenWindowCenter", "v2f", &[0u8; 8]);
    attr(&mut f, "screenWindowWidth", "float", &1.0f32.to_le_bytes());
    f.push(0);
    let line_bytes = (w * 3 * 4) as usize;
    let first = f.len() + 8 * h as usize;
    for y in 0..h as usize {
        f.extend_from_slice(&((first + y * (8 + line_bytes)) as u64).to_le_bytes());
    }
    for y in 0..h {
        f.extend_from_slice(&(y as i32).to_le_bytes());
        f.extend_from_slice(&(line_bytes as i32).to_le_bytes());
        for c in [2usize, 1, 0] {
            for x in 0..w {
                f.extend_from_slice(&rgb[((y * w + x) * 3) as usize + c].to_le_bytes());
            }
        }
    }
    std::fs::write(path, f).unwrap();
}

#[test]
fn loads_what_the_pixels_give() {
    let (w, h) = (24u32, 12u32);
    let rgb: Vec<f32> = (0..w * h * 3).map(|i| 0.1 + (i % 17) as f32 * 0.25).collect();
    let dir = std::env::temp_dir().join(format!("adaptenv-rs-exr-ok-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("sky.exr");
    write_exr(&path, &rgb, w, h);
    let map = EnvMap::load_exr(&path, &EnvMapOptions::new()).unwrap();
    let reference = EnvMap::new(&Image::new(&rgb, w, h, 3)).unwrap();
    let (a, b) = (map.info().unwrap(), reference.info().unwrap());
    assert_eq!((a.width, a.height, a.channels), (w, h, 3));
    assert_eq!(a.total_weight.to_bits(), b.total_weight.to_bits());
    for y in 0..h {
        for x in 0..w {
            let d = map.pixel_to_direction(x as f64 + 0.5, y as f64 + 0.5).unwrap();
            let i = ((y * w + x) * 3) as usize;
            assert_eq!(map.eval(d).unwrap(), [rgb[i], rgb[i + 1], rgb[i + 2]]);
        }
    }
    let s = Sampler::new(&map).unwrap();
    let smp = s.sample([0.3, 0.6]).unwrap();
    assert_eq!(s.pdf(smp.direction).unwrap(), smp.pdf);
    let red = EnvMap::load_exr(&path, &EnvMapOptions::new().importance(Importance::Channel).importance_channel(0))
        .unwrap();
    assert_ne!(red.info().unwrap().total_weight, a.total_weight);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn missing_and_broken_files() {
    let dir = std::env::temp_dir().join(format!("adaptenv-rs-exr-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let missing = dir.join("missing.exr");
    let e = EnvMap::load_exr(&missing, &EnvMapOptions::new()).unwrap_err();
    assert_eq!(e.status(), Status::Io);
    assert!(e.message().contains("missing.exr"), "{e}");
    let broken = dir.join("broken.exr");
    std::fs::write(&broken, b"this is not an OpenEXR file").unwrap();
    let e = EnvMap::load_exr(&broken, &EnvMapOptions::new()).unwrap_err();
    assert_eq!(e.status(), Status::CorruptData);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_path_with_a_nul_byte_is_refused_not_cut_short() {
    let dir = std::env::temp_dir().join(format!("adaptenv-rs-exr-nul-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let good = dir.join("a.exr");
    let rgb = vec![0.5f32; 8 * 4 * 3];
    write_exr(&good, &rgb, 8, 4);
    EnvMap::load_exr(&good, &EnvMapOptions::new()).unwrap(); // the part before the NUL loads
    let mut with_nul = good.clone().into_os_string();
    with_nul.push("\0/../night.exr");
    let e = EnvMap::load_exr(std::path::Path::new(&with_nul), &EnvMapOptions::new()).unwrap_err();
    assert_eq!(e.status(), Status::InvalidArgument, "{e}");
    assert!(e.message().contains("NUL"), "{e}");
    // std refuses it the same way.
    assert_eq!(std::fs::File::open(&with_nul).unwrap_err().kind(), std::io::ErrorKind::InvalidInput);
    std::fs::remove_dir_all(&dir).unwrap();
}
