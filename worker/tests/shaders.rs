//! Every WGSL file is embedded, composes, and passes naga's validator.

use std::path::Path;

use comvs_worker::gpu::shader::{SHADERS, compose};

fn wgsl_files(dir: &Path, base: &Path, out: &mut Vec<String>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            wgsl_files(&p, base, out);
        } else if p.extension().is_some_and(|x| x == "wgsl") {
            out.push(
                p.strip_prefix(base)
                    .unwrap()
                    .to_str()
                    .unwrap()
                    .replace('\\', "/"),
            );
        }
    }
}

fn validate(name: &str, source: &str) {
    let module = naga::front::wgsl::parse_str(source)
        .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(source)));
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    )
    .validate(&module)
    .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(source)));
}

#[test]
fn every_wgsl_file_is_embedded() {
    let dir = comvs_core::testing::repo_root().join("shaders");
    let mut on_disk = Vec::new();
    wgsl_files(&dir, &dir, &mut on_disk);
    on_disk.sort();
    let mut embedded: Vec<String> = SHADERS.iter().map(|(p, _)| p.to_string()).collect();
    embedded.sort();
    assert_eq!(
        on_disk, embedded,
        "gpu::shader::SHADERS must list every file in shaders/"
    );
}

#[test]
fn every_shader_composes_and_validates() {
    for (path, _) in SHADERS {
        // Helpers are checked on their own too: they must be valid modules by themselves.
        let source = compose(path).unwrap_or_else(|e| panic!("{path}: {e}"));
        validate(path, &source);
        let entry_points = source.matches("@compute").count();
        if path.starts_with("common/") {
            assert_eq!(entry_points, 0, "{path}: helpers have no entry points");
        } else {
            assert_eq!(entry_points, 1, "{path}: one entry point per file");
        }
    }
}

#[test]
fn subgroup_kernels_validate_for_every_subgroup_size() {
    use comvs_worker::gpu::lanes;
    // The file is what the host writes for 8 lanes, so it validates and runs as it stands.
    assert_eq!(
        lanes::lanes_wgsl(8),
        comvs_worker::gpu::shader::source(lanes::LANES_FILE).unwrap()
    );
    // The host writes the lane sums for the device's lanes; only one size runs on any
    // machine, so each one is at least checked by naga here.
    for name in [
        "sort_radix_histogram_subgroup.wgsl",
        "sort_radix_scatter_subgroup.wgsl",
        "scan_blocks_subgroup.wgsl",
    ] {
        for n in [4, 8, 16] {
            let source = lanes::compose(name, n).unwrap();
            validate(&format!("{name} ({n} lanes)"), &source);
            assert!(source.contains(&format!("const SG: u32 = {n}u;")));
            // Three walks over the lanes, each a broadcast from every lane.
            assert_eq!(
                source.matches("subgroupBroadcast(x, ").count() as u32,
                3 * n,
                "{name}"
            );
        }
        assert!(lanes::compose(name, 32).is_err());
    }
    // A kernel without the include is refused rather than run with the wrong lanes.
    assert!(lanes::compose("scan_blocks.wgsl", 8).is_err());
}

/// A Rust GPU struct as the WGSL side must see it: its size and (WGSL member, byte offset)
/// in order. A Rust `[[f32; 4]; 3]` field stands for three `vec4<f32>` members NAME0..NAME2.
struct Layout {
    name: &'static str,
    size: usize,
    members: Vec<(String, usize)>,
}

macro_rules! layout {
    ($t:ty { $($field:ident $(* $rows:literal)?),* $(,)? }) => {{
        let mut members = Vec::new();
        $(
            let at = std::mem::offset_of!($t, $field);
            let name = stringify!($field);
            let rows: usize = [$($rows,)? 1usize][0];
            if rows == 1 {
                members.push((name.to_string(), at));
            } else {
                for r in 0..rows {
                    members.push((format!("{name}{r}"), at + 16 * r));
                }
            }
        )*
        Layout {
            name: stringify!($t),
            size: std::mem::size_of::<$t>(),
            members,
        }
    }};
}

fn rust_layouts() -> Vec<Layout> {
    use comvs_worker::gpu::scan::ScanParams;
    use comvs_worker::gpu::sort::RadixParams;
    use comvs_worker::mvs::patchmatch::gpu::{PatchMatchParams, SourceCamera, UpsampleParams};
    use comvs_worker::mvs::pyramid::ImageDims;
    use comvs_worker::splat::densify::DensifyStatsParams;
    use comvs_worker::splat::losses::{LossParams, MultiviewParams};
    use comvs_worker::splat::optimizer::AdamParams;
    use comvs_worker::splat::render::{CountParams, SplatParams};
    vec![
        layout!(SplatParams {
            width, height, tiles_x, tiles_y, n_gaussians, sh_coeffs, flags, sh_active, k,
            w2c * 3, centre, background, near, alpha_threshold, min_transmittance, low_pass,
            limits,
        }),
        layout!(CountParams {
            n,
            tiles_x,
            n_tiles,
            _pad0
        }),
        layout!(ScanParams {
            n,
            _pad0,
            _pad1,
            _pad2
        }),
        layout!(RadixParams {
            n,
            shift,
            n_blocks,
            _pad
        }),
        layout!(ImageDims {
            width,
            height,
            src_width,
            src_height
        }),
        layout!(UpsampleParams {
            width,
            height,
            coarse_width,
            coarse_height,
            k,
            coarse_k
        }),
        layout!(PatchMatchParams {
            width,
            height,
            n_src,
            top_k,
            fx,
            fy,
            cx,
            cy,
            depth_min,
            depth_max,
            sigma_color,
            bad_cost,
            colour,
            seed,
            perturbation,
            geom_weight,
            geom_max,
            flags,
            iteration,
            sigma_spatial,
        }),
        layout!(SourceCamera { ref_to_src * 3, src_to_ref * 3, k, size }),
        layout!(LossParams {
            width,
            height,
            n_gaussians,
            record_stride,
            dssim,
            w_rgb,
            w_depth,
            w_depth_normal,
            w_flatten,
            inv_depth_count,
            _pad0,
            _pad1,
            k,
        }),
        layout!(MultiviewParams {
            width, height, src_width, src_height, k_ref, k_src, rt * 3, radius, sample_stride,
            sample_offset, _pad0, cap, max_error, w_geometric, w_photometric, inv_samples, _pad1,
            _pad2, _pad3,
        }),
        layout!(DensifyStatsParams {
            n,
            _pad0,
            half_width,
            half_height
        }),
        layout!(AdamParams {
            n,
            stride,
            _pad0,
            _pad1,
            beta1,
            beta2,
            eps,
            bias1,
            bias2,
            _pad2,
            _pad3,
            _pad4,
        }),
    ]
}

/// Every `#[repr(C)]` struct the kernels read matches its WGSL struct member by member (name,
/// offset, total size), in every shader that declares it (naga reflection).
#[test]
fn gpu_structs_match_their_wgsl_structs_field_by_field() {
    let layouts = rust_layouts();
    let mut seen = vec![0usize; layouts.len()];
    for (path, _) in SHADERS.iter().filter(|(p, _)| !p.starts_with("common/")) {
        let source = compose(path).unwrap();
        let module = naga::front::wgsl::parse_str(&source).unwrap();
        for (_, ty) in module.types.iter() {
            let (Some(name), naga::TypeInner::Struct { members, span }) = (&ty.name, &ty.inner)
            else {
                continue;
            };
            let Some(k) = layouts.iter().position(|l| l.name == name) else {
                continue;
            };
            let l = &layouts[k];
            let wgsl: Vec<(String, usize)> = members
                .iter()
                .map(|m| (m.name.clone().unwrap_or_default(), m.offset as usize))
                .collect();
            assert_eq!(wgsl, l.members, "{path}: struct {name} (WGSL vs Rust)");
            assert_eq!(*span as usize, l.size, "{path}: struct {name} size");
            seen[k] += 1;
        }
    }
    for (l, n) in layouts.iter().zip(seen) {
        assert!(n > 0, "struct {} is in no shader", l.name);
    }
}
