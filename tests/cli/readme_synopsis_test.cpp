// The README describes every command and every option: each command the overview help lists
// is named there as `vkflow COMMAND`, and each option its own help names (--name) appears in the
// README's text (a short form "-o, --output" counts as named when either is there).
#include <gtest/gtest.h>

#include <regex>
#include <set>
#include <sstream>
#include <string>

#include "support/test_support.hpp"
#include "tool_runner.hpp"

namespace vkflow {
namespace {

class ReadmeSynopsis : public testing::ToolTest {
 protected:
  // The commands of `vkflow help`: the first word of each indented overview line.
  std::set<std::string> commands() {
    const auto overview = run({"help"});
    EXPECT_EQ(overview.status, 0) << overview.err;
    std::set<std::string> names;
    std::istringstream lines(overview.out);
    const std::regex entry(R"(^  ([a-z][a-z-]+) )");
    for (std::string line; std::getline(lines, line);) {
      std::smatch m;
      if (std::regex_search(line, m, entry) && m[1] != "help") names.insert(m[1]);
    }
    return names;
  }
};

TEST_F(ReadmeSynopsis, NamesEveryCommandAndOption) {
  const std::string readme = testing::file_text(testing::source_dir() / "README.md");
  ASSERT_FALSE(readme.empty());
  const std::set<std::string> names = commands();
  EXPECT_GE(names.size(), 10u) << "the overview's command list was not found";
  const std::regex option(R"((-[a-z], )?(--[a-z][a-z0-9-]*))");
  for (const std::string& command : names) {
    SCOPED_TRACE(command);
    EXPECT_NE(readme.find("vkflow " + command), std::string::npos)
        << "README.md does not name `vkflow " << command << "`";
    const auto help = run({"help", command});
    ASSERT_EQ(help.status, 0) << help.err;
    for (std::sregex_iterator it(help.out.begin(), help.out.end(), option), end; it != end; ++it) {
      const std::string short_form = (*it)[1].matched ? (*it)[1].str().substr(0, 2) : "";
      const std::string long_form = (*it)[2];
      const bool named =
          readme.find(long_form) != std::string::npos ||
          (!short_form.empty() && readme.find("`" + short_form) != std::string::npos);
      EXPECT_TRUE(named) << "README.md does not mention " << long_form << " of `vkflow " << command
                         << "`";
    }
  }
}

}  // namespace
}  // namespace vkflow
