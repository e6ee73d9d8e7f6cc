// A hostile safetensors header must not reach the terminal raw: errors quote it with every byte
// outside printable ASCII escaped as \xNN, and only a short excerpt of it.
#include <gtest/gtest.h>

#include <cstdint>
#include <string>
#include <vector>

#include "raft/safetensors.hpp"

namespace vkflow::st {
namespace {

std::vector<uint8_t> file_with_header(const std::string& header) {
  std::vector<uint8_t> bytes;
  bytes.reserve(8 + header.size() + 64);
  const uint64_t length = header.size();
  for (int i = 0; i < 8; ++i) bytes.push_back(static_cast<uint8_t>(length >> (8 * i)));
  for (const char c : header) bytes.push_back(static_cast<uint8_t>(c));
  bytes.resize(bytes.size() + 64);  // room for any data_offsets below
  return bytes;
}

// Nothing a terminal would act on: printable ASCII only.
::testing::AssertionResult printable_only(const std::string& text) {
  for (size_t i = 0; i < text.size(); ++i) {
    const auto c = static_cast<unsigned char>(text[i]);
    if (c < 0x20 || c >= 0x7f)
      return ::testing::AssertionFailure()
             << "byte " << int(c) << " at " << i << " of the message: " << text.substr(0, 200);
  }
  return ::testing::AssertionSuccess();
}

TEST(SafetensorsMessages, RawBytesInBrokenJsonAreEscapedAndCut) {
  // A key of 20000 bytes that ends in a C1 control byte (CSI, not valid UTF-8) and a terminal
  // sequence: the parser's message quotes the whole token it last read.
  std::string header = R"({"x": {"dtype": "F32", "shape": [1], "data_offsets": [0, 4]}, ")";
  header += std::string(20000, 'A') + "\x9b" + "2J\x1b[31m";
  auto file = read_safetensors(file_with_header(header));
  ASSERT_FALSE(file.ok());
  EXPECT_EQ(file.error().code, ErrorCode::kFormat);
  const std::string& message = file.error().message;
  EXPECT_TRUE(printable_only(message));
  EXPECT_NE(message.find("not valid JSON"), std::string::npos) << message;
  EXPECT_LT(message.size(), 600u) << "the excerpt is not cut: " << message.size() << " bytes";
}

TEST(SafetensorsMessages, ControlCharactersInANameAreEscaped) {
  // JSON allows control characters in strings when written as \u escapes: the parsed name then
  // holds ESC and BEL (a terminal title change), and a non-ASCII byte pair.
  const std::string name = R"(\u001b]0;owned\u0007\u00e9)";
  const std::string header =
      R"({")" + name + R"(": {"dtype": "Q9", "shape": [1], "data_offsets": [0, 4]}})";
  auto file = read_safetensors(file_with_header(header));
  ASSERT_FALSE(file.ok());
  const std::string& message = file.error().message;
  EXPECT_TRUE(printable_only(message));
  EXPECT_NE(message.find("'\\x1b]0;owned\\x07\\xc3\\xa9'"), std::string::npos) << message;
}

TEST(SafetensorsMessages, ALongNameIsCut) {
  const std::string header = R"({")" + std::string(5000, 'n') +
                             R"(": {"dtype": "Q9", "shape": [1], "data_offsets": [0, 4]}})";
  auto file = read_safetensors(file_with_header(header));
  ASSERT_FALSE(file.ok());
  EXPECT_LT(file.error().message.size(), 400u) << file.error().message;
  EXPECT_NE(file.error().message.find("(5000 bytes)"), std::string::npos) << file.error().message;
}

}  // namespace
}  // namespace vkflow::st
