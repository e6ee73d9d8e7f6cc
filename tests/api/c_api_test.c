/* The C API from C: runs RAFT-small on a golden fixture through libvkflow.so and compares the
 * flow with torchvision's. Usage: c_api_test WEIGHTS FIXTURE (build/golden files).
 * Exit status 0 on success, 1 on a failed check, 77 when the fixtures are missing. */
#define _POSIX_C_SOURCE 200112L /* setenv */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "c_test_support.h"
#include "vkflow/vkflow.h"

int main(int argc, char** argv) {
  if (argc != 3) {
    fprintf(stderr, "usage: %s WEIGHTS FIXTURE\n", argv[0]);
    return 1;
  }
  size_t fixture_size = 0;
  unsigned char* fixture = read_file(argv[2], &fixture_size);
  if (!fixture) {
    fprintf(stderr, "fixture %s missing\n", argv[2]);
    return 77;
  }
  const int width = 160, height = 128;
  size_t n1 = 0, n2 = 0, nflow = 0;
  const unsigned char* image1 = tensor_data(fixture, fixture_size, "image1", &n1);
  const unsigned char* image2 = tensor_data(fixture, fixture_size, "image2", &n2);
  const unsigned char* flow_up = tensor_data(fixture, fixture_size, "flow_up", &nflow);
  CHECK(image1 && image2 && flow_up);
  CHECK(n1 == (size_t)width * height * 3 && n2 == n1);
  CHECK(nflow == (size_t)width * height * 2 * sizeof(float));
  if (failures) return 1;

  int major = -1, minor = -1, patch = -1;
  vkflow_version(&major, &minor, &patch);
  char expected[64];
  snprintf(expected, sizeof expected, "%d.%d.%d", major, minor, patch);
  CHECK(major >= 0 && strcmp(expected, vkflow_version_string()) == 0);

  /* Errors as values: junk weights, then NULL arguments. */
  vkflow_engine engine = NULL;
  const unsigned char junk[16] = {1, 2, 3};
  CHECK(vkflow_engine_create_from_memory(junk, sizeof junk, NULL, &engine) == VKFLOW_ERROR_FORMAT);
  CHECK(engine == NULL);
  CHECK(strlen(vkflow_last_error_message()) > 0);
  CHECK(vkflow_last_error_hint() == VKFLOW_HINT_NONE);
  CHECK(vkflow_session_create(NULL, NULL) == VKFLOW_ERROR_INVALID_ARGUMENT);
  CHECK(strcmp(vkflow_status_string(VKFLOW_OK), "ok") == 0);
  CHECK(width >= VKFLOW_MIN_IMAGE_SIDE && height >= VKFLOW_MIN_IMAGE_SIDE);

  /* The default model comes from $VKFLOW_WEIGHTS first; one that names no file is an error
   * whose hint says to pass weights. */
  setenv("VKFLOW_WEIGHTS", "no-such-dir/absent.safetensors", 1);
  CHECK(vkflow_engine_create_default(NULL, &engine) == VKFLOW_ERROR_IO);
  CHECK(engine == NULL);
  CHECK(vkflow_last_error_hint() == VKFLOW_HINT_PASS_WEIGHTS);
  CHECK(strstr(vkflow_last_error_message(), "absent.safetensors") != NULL);
  setenv("VKFLOW_WEIGHTS", argv[1], 1);
  CHECK(vkflow_engine_create_default(NULL, &engine) == VKFLOW_OK);
  CHECK(engine && vkflow_engine_architecture(engine) == VKFLOW_ARCHITECTURE_SMALL);
  vkflow_engine_destroy(engine);
  engine = NULL;

  vkflow_engine_options engine_options;
  vkflow_engine_options_init(&engine_options);
  engine_options.expected_architecture = VKFLOW_ARCHITECTURE_LARGE;
  CHECK(vkflow_engine_create_from_file(argv[1], &engine_options, &engine) ==
        VKFLOW_ERROR_INVALID_ARGUMENT);
  engine_options.expected_architecture = VKFLOW_ARCHITECTURE_SMALL;
  vkflow_status status = vkflow_engine_create_from_file(argv[1], &engine_options, &engine);
  if (status != VKFLOW_OK) {
    fprintf(stderr, "engine: %s: %s\n", vkflow_status_string(status), vkflow_last_error_message());
    return 1;
  }
  CHECK(vkflow_engine_architecture(engine) == VKFLOW_ARCHITECTURE_SMALL);
  printf("device: %s\n", vkflow_engine_device_name(engine));

  vkflow_session session = NULL;
  CHECK(vkflow_session_create(engine, &session) == VKFLOW_OK);
  vkflow_engine_destroy(engine); /* the session keeps what it needs */

  const vkflow_image a = {image1, width, height, 0, VKFLOW_PIXEL_RGB8};
  const vkflow_image b = {image2, width, height, 0, VKFLOW_PIXEL_RGB8};
  float* flow = malloc((size_t)width * height * 2 * sizeof(float));
  const vkflow_flow_buffer out = {flow, width, height, 0};
  status = vkflow_session_estimate(session, &a, &b, NULL, &out); /* defaults: 12 iterations */
  if (status != VKFLOW_OK) fprintf(stderr, "estimate: %s\n", vkflow_last_error_message());
  CHECK(status == VKFLOW_OK);

  /* torchvision stores 1x2xHxW planes; ours is interleaved. Bound: as the C++ golden tests
   * (measured <= 6e-5 px on lavapipe; 8e-4 px leaves room for other devices' rounding). */
  double worst = 0;
  const size_t plane = (size_t)width * height;
  for (size_t p = 0; p < plane; ++p)
    for (int k = 0; k < 2; ++k) {
      float want;
      memcpy(&want, flow_up + (k * plane + p) * sizeof(float), sizeof want);
      const double d = fabs((double)flow[2 * p + k] - want);
      worst = d != d ? INFINITY : (d > worst ? d : worst);
    }
  printf("C API vs torchvision: max |diff| %g px\n", worst);
  CHECK(worst <= 8e-4);

  /* A wrong output size is refused; an old, shorter options struct still works. */
  const vkflow_flow_buffer wrong = {flow, width / 8, height / 8, 0};
  CHECK(vkflow_session_estimate(session, &a, &b, NULL, &wrong) == VKFLOW_ERROR_INVALID_ARGUMENT);
  vkflow_estimate_options options;
  vkflow_estimate_options_init(&options);
  options.iterations = 2;
  options.struct_size = offsetof(vkflow_estimate_options, correlation);
  CHECK(vkflow_session_estimate(session, &a, &b, &options, &out) == VKFLOW_OK);

  vkflow_session_stats stats;
  stats.struct_size = sizeof stats;
  CHECK(vkflow_session_get_stats(session, &stats) == VKFLOW_OK);
  CHECK(stats.frames == 2);
  CHECK(stats.buffers_created > 0);

  vkflow_session_destroy(session);

  /* Destroyed and made-up handles are refused, not dereferenced; destroying twice is harmless. */
  CHECK(vkflow_session_estimate(session, &a, &b, NULL, &out) == VKFLOW_ERROR_INVALID_HANDLE);
  CHECK(strstr(vkflow_last_error_message(), "not a live handle") != NULL);
  CHECK(vkflow_session_get_stats(session, &stats) == VKFLOW_ERROR_INVALID_HANDLE);
  vkflow_session_reset_warm_start(session);
  vkflow_session_destroy(session);
  vkflow_session made_up = (vkflow_session)(void*)&stats;
  CHECK(vkflow_session_estimate(made_up, &a, &b, NULL, &out) == VKFLOW_ERROR_INVALID_HANDLE);
  vkflow_session_destroy(made_up);
  vkflow_session no_session = NULL;
  CHECK(vkflow_session_create(engine, &no_session) == VKFLOW_ERROR_INVALID_HANDLE);
  CHECK(no_session == NULL);
  CHECK(vkflow_engine_architecture(engine) == VKFLOW_ARCHITECTURE_ANY);
  CHECK(strcmp(vkflow_engine_device_name(engine), "") == 0);
  vkflow_engine_destroy(engine);
  /* An engine handle is not a session handle, and the reverse. */
  vkflow_engine other = NULL;
  CHECK(vkflow_engine_create_from_file(argv[1], NULL, &other) == VKFLOW_OK);
  CHECK(vkflow_session_estimate((vkflow_session)(void*)other, &a, &b, NULL, &out) ==
        VKFLOW_ERROR_INVALID_HANDLE);
  vkflow_session second = NULL;
  CHECK(vkflow_session_create(other, &second) == VKFLOW_OK);
  CHECK(vkflow_session_create((vkflow_engine)(void*)second, &session) ==
        VKFLOW_ERROR_INVALID_HANDLE);
  CHECK(second != session);
  vkflow_session_destroy(second);
  vkflow_engine_destroy(other);
  CHECK(strcmp(vkflow_status_string(VKFLOW_ERROR_INVALID_HANDLE), "invalid handle") == 0);
  CHECK(strcmp(vkflow_status_string(VKFLOW_ERROR_TIMEOUT), "timeout") == 0);
  CHECK(strcmp(vkflow_status_string(VKFLOW_ERROR_BUSY), "busy") == 0);
  CHECK(strcmp(vkflow_status_string(VKFLOW_ERROR_NON_FINITE), "non-finite flow") == 0);
  CHECK(strcmp(vkflow_status_string(VKFLOW_ERROR_NON_FINITE + 1), "unknown status") == 0);
  free(flow);
  free(fixture);
  if (failures) fprintf(stderr, "%d check(s) failed\n", failures);
  return failures ? 1 : 0;
}
