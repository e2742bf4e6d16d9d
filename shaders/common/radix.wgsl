// Shared by the two kernels of one LSD radix-sort pass (4-bit digits, blocks of 256 keys).
// The histogram is stored digit-major, hist[digit * n_blocks + block], so its exclusive scan
// gives every (digit, block) its output offset and the sort is stable.

struct RadixParams {
    n: u32,
    shift: u32,
    n_blocks: u32,
    _pad: u32,
}

const RADIX_WORKGROUP: u32 = 256u;
const RADIX_DIGITS: u32 = 16u;

fn radix_digit(key: u32, shift: u32) -> u32 {
    return (key >> shift) & 15u;
}
