// The window of Gaussian records one dispatch covers (worker/src/splat/window.rs): the record
// buffers (parameters, gradients) are bound from record `first` on and hold `count` records,
// so that no binding exceeds the device's limit. Local record j is Gaussian first + j; the
// per-Gaussian outputs stay whole and are indexed by the global id.
// Mirrors `RecordWindow` in worker/src/splat/window.rs.
struct RecordWindow {
    first: u32,
    count: u32,
    _pad0: u32,
    _pad1: u32,
}
