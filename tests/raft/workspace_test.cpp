// The workspace's tensors by name: kept while their shape holds, remade between recordings
// when it changes, and never remade within one (commands recorded earlier use the buffer).
#include "raft/workspace.hpp"

#include <gtest/gtest.h>

#include "support/vulkan_fixture.hpp"

namespace vkflow::raft {
namespace {

class WorkspaceTest : public testing::VulkanTest {
 protected:
  std::unique_ptr<Workspace> workspace() {
    return Workspace::create(ctx(), 64, 96, Pad{}, CorrelationMode::kVolume, 64 * 96 * 3);
  }
};

TEST_F(WorkspaceTest, KeepsATensorWhileItsShapeHolds) {
  auto ws = workspace();
  ws->begin_recording();
  DeviceTensor& a = ws->tensor(ctx(), "x", 1, 8, 8, 12);
  DeviceTensor& b = ws->tensor(ctx(), "x", 1, 8, 8, 12);
  EXPECT_EQ(&a, &b);
  EXPECT_EQ(a.buffer.handle(), b.buffer.handle());
}

TEST_F(WorkspaceTest, RemakesATensorOfAnotherShapeInTheNextRecording) {
  auto ws = workspace();
  ws->begin_recording();
  ws->tensor(ctx(), "x", 1, 8, 8, 12);
  ws->begin_recording();
  const DeviceTensor& t = ws->tensor(ctx(), "x", 1, 4, 8, 12);
  EXPECT_EQ(t.c, 4);
}

TEST_F(WorkspaceTest, RefusesTwoShapesOfOneNameInOneRecording) {
  auto ws = workspace();
  ws->begin_recording();
  ws->tensor(ctx(), "x", 1, 8, 8, 12);
  for (const bool half : {false, true}) {
    if (half && !ctx().info().storage_16bit) continue;
    try {
      ws->tensor(ctx(), "x", 1, half ? 8 : 4, 8, 12, rt::MemoryKind::kDevice, half);
      ADD_FAILURE() << "no error for a second " << (half ? "precision" : "shape");
    } catch (const Exception& e) {
      EXPECT_EQ(e.error().code, ErrorCode::kInternal);
      EXPECT_NE(std::string(e.what()).find("'x'"), std::string::npos) << e.what();
    }
  }
  // The first tensor is intact.
  EXPECT_EQ(ws->tensor(ctx(), "x", 1, 8, 8, 12).c, 8);
}

}  // namespace
}  // namespace vkflow::raft
