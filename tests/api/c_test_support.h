/* Shared by the C API's C test programs: a CHECK that counts failures, and the golden
 * fixtures read without any library (a whole file; one tensor of a safetensors file). */
#ifndef VKFLOW_TESTS_API_C_TEST_SUPPORT_H
#define VKFLOW_TESTS_API_C_TEST_SUPPORT_H

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int failures = 0;
#define CHECK(cond)                                                            \
  do {                                                                         \
    if (!(cond)) {                                                             \
      fprintf(stderr, "%s:%d: check failed: %s\n", __FILE__, __LINE__, #cond); \
      ++failures;                                                              \
    }                                                                          \
  } while (0)

static unsigned char* read_file(const char* path, size_t* size) {
  FILE* f = fopen(path, "rb");
  if (!f) return NULL;
  fseek(f, 0, SEEK_END);
  long n = ftell(f);
  fseek(f, 0, SEEK_SET);
  unsigned char* bytes = n > 0 ? malloc((size_t)n) : NULL;
  if (bytes && fread(bytes, 1, (size_t)n, f) != (size_t)n) {
    free(bytes);
    bytes = NULL;
  }
  fclose(f);
  *size = bytes ? (size_t)n : 0;
  return bytes;
}

/* The data of tensor `name` in a safetensors file: its entry's "data_offsets":[begin,end]. */
static const unsigned char* tensor_data(const unsigned char* file, size_t size, const char* name,
                                        size_t* bytes) {
  if (size < 8) return NULL;
  unsigned long long header = 0;
  for (int i = 7; i >= 0; --i) header = header * 256 + file[i];
  if (8 + header > size) return NULL;
  char* json = malloc((size_t)header + 1);
  memcpy(json, file + 8, (size_t)header);
  json[header] = 0;
  char key[64];
  snprintf(key, sizeof key, "\"%s\"", name);
  const char* entry = strstr(json, key);
  const char* offsets = entry ? strstr(entry, "\"data_offsets\"") : NULL;
  unsigned long long begin = 0, end = 0;
  const int ok =
      offsets && sscanf(offsets, "\"data_offsets\" : [ %llu , %llu ]", &begin, &end) == 2;
  free(json);
  if (!ok || 8 + header + end > size || end < begin) return NULL;
  *bytes = (size_t)(end - begin);
  return file + 8 + header + begin;
}

#endif /* VKFLOW_TESTS_API_C_TEST_SUPPORT_H */
