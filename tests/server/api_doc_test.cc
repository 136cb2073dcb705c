// docs/api.md must describe the proto as it is: a section per RPC with its
// request and response types, and a mention of every message and enum.
#include <fstream>
#include <sstream>

#include <gtest/gtest.h>

#include "aloft/v1/planner.pb.h"

namespace aloft {
namespace {

std::string ReadDoc() {
  std::ifstream in(API_DOC_PATH);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

TEST(ApiDocTest, EveryRpcHasASectionNamingItsTypes) {
  const std::string doc = ReadDoc();
  ASSERT_FALSE(doc.empty()) << API_DOC_PATH;
  const auto* file = v1::Vec3::descriptor()->file();
  ASSERT_EQ(file->service_count(), 1);
  const auto* service = file->service(0);
  for (int i = 0; i < service->method_count(); ++i) {
    const auto* m = service->method(i);
    const std::string heading = "### " + m->name() + "\n";
    const auto at = doc.find(heading);
    ASSERT_NE(at, std::string::npos) << "docs/api.md lacks a section for " << m->name();
    const auto next = doc.find("\n### ", at + heading.size());
    const std::string section = doc.substr(at, next - at);
    EXPECT_NE(section.find(m->input_type()->name()), std::string::npos)
        << m->name() << " section does not name " << m->input_type()->name();
    EXPECT_NE(section.find(m->output_type()->name()), std::string::npos)
        << m->name() << " section does not name " << m->output_type()->name();
  }
}

TEST(ApiDocTest, EveryTopLevelMessageAndEnumIsMentioned) {
  const std::string doc = ReadDoc();
  const auto* file = v1::Vec3::descriptor()->file();
  for (int i = 0; i < file->message_type_count(); ++i) {
    const std::string name = file->message_type(i)->name();
    EXPECT_NE(doc.find("`" + name), std::string::npos) << name;
  }
  for (int i = 0; i < file->enum_type_count(); ++i) {
    const std::string name = file->enum_type(i)->name();
    EXPECT_NE(doc.find("`" + name), std::string::npos) << name;
  }
}

}  // namespace
}  // namespace aloft
