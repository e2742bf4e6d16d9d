// Linear invocation index for 1-D kernels launched as a 2-D grid of workgroups
// (gpu::linear_workgroups folds more than 65,535 workgroups into y).
fn linear_index(workgroup: vec3<u32>, num_workgroups: vec3<u32>, local_index: u32, workgroup_size: u32) -> u32 {
    return (workgroup.y * num_workgroups.x + workgroup.x) * workgroup_size + local_index;
}
