#version 450
// Device FMA peak: eight independent vec4 multiply-add chains per invocation, no memory
// traffic inside the loop. Used by the micro-benchmark as the yardstick for kernels.
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(std430, binding = 0) writeonly buffer Out { vec4 sink[]; };
layout(push_constant) uniform Push { uint iterations; float seed; } pc;

void main() {
  vec4 a = vec4(pc.seed, 0.5, 0.25, 0.125);
  vec4 m = vec4(0.999, 0.998, 0.997, 0.996);
  vec4 c0 = a, c1 = a + 1.0, c2 = a + 2.0, c3 = a + 3.0;
  vec4 c4 = a + 4.0, c5 = a + 5.0, c6 = a + 6.0, c7 = a + 7.0;
  for (uint i = 0u; i < pc.iterations; ++i) {
    c0 = fma(c0, m, a); c1 = fma(c1, m, a); c2 = fma(c2, m, a); c3 = fma(c3, m, a);
    c4 = fma(c4, m, a); c5 = fma(c5, m, a); c6 = fma(c6, m, a); c7 = fma(c7, m, a);
  }
  // The sum keeps every chain live.
  sink[gl_GlobalInvocationID.x] = c0 + c1 + c2 + c3 + c4 + c5 + c6 + c7;
}
