// The uniform of one prefix-scan level (scan_blocks, scan_add). Mirrors `ScanParams` in
// worker/src/gpu/scan.rs.
struct ScanParams {
    n: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}
