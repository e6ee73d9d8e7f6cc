#version 450
// Fills a buffer with a constant: the runtime's smoke test kernel.
layout(local_size_x_id = 0) in;
layout(std430, binding = 0) writeonly buffer Out { float data[]; } out_buf;
layout(push_constant) uniform Push { uint count; float value; } pc;
void main() {
  uint i = gl_GlobalInvocationID.x;
  if (i < pc.count) out_buf.data[i] = pc.value;
}
