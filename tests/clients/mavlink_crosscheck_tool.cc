// aloft's side of mavlink_crosscheck_test (with node/mavlink_crosscheck.mjs):
//   mavlink_crosscheck_tool check FILE          parse each frame (hex, one a line), re-encode it with the
//                                               same system, component and sequence, compare the bytes
//   mavlink_crosscheck_tool generate FILE N SEED  N random messages of each type, one frame a line
#include <cstdio>
#include <fstream>
#include <iostream>
#include <string>

#include "clients/bridge/mavlink.h"
#include "tests/clients/mavlink_random.h"

namespace {

using namespace aloft::bridge::mavlink;

std::vector<std::uint8_t> FromHex(const std::string& hex) {
  std::vector<std::uint8_t> out;
  for (std::size_t i = 0; i + 1 < hex.size(); i += 2) {
    out.push_back(static_cast<std::uint8_t>(std::stoi(hex.substr(i, 2), nullptr, 16)));
  }
  return out;
}

std::string ToHex(const std::vector<std::uint8_t>& bytes) {
  std::string out;
  char buf[3];
  for (std::uint8_t b : bytes) {
    std::snprintf(buf, sizeof buf, "%02x", b);
    out += buf;
  }
  return out;
}

int Check(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  int frames = 0, mismatches = 0;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    ++frames;
    const std::vector<std::uint8_t> bytes = FromHex(line);
    Parser parser;
    const std::vector<Frame> parsed = parser.Push(bytes);
    std::string again;
    if (parsed.size() == 1) {
      Encoder encoder(parsed[0].system_id, parsed[0].component_id);
      encoder.set_next_sequence(parsed[0].sequence);
      again = ToHex(encoder.Encode(parsed[0].message));
    }
    if (again != line && ++mismatches <= 5) std::cout << "frame " << frames << ": node " << line << " aloft " << again << "\n";
  }
  std::cout << "aloft: " << frames - mismatches << " of " << frames << " node-mavlink frames parsed and re-encoded "
            << "byte-identical\n";
  return frames > 0 && mismatches == 0 ? 0 : 1;
}

int Generate(const std::string& path, int per_type, unsigned seed) {
  std::mt19937 g(seed);
  std::ofstream out(path);
  int n = 0;
  for (const Message& m : RandomMessages(g, per_type)) {
    Encoder encoder(static_cast<std::uint8_t>(1 + n % 254), 191);
    encoder.set_next_sequence(static_cast<std::uint8_t>(n));
    out << ToHex(encoder.Encode(m)) << "\n";
    ++n;
  }
  std::cout << "aloft: " << n << " frames written\n";
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string mode = argc > 2 ? argv[1] : "";
  if (mode == "check") return Check(argv[2]);
  if (mode == "generate" && argc > 4) return Generate(argv[2], std::stoi(argv[3]), static_cast<unsigned>(std::stoul(argv[4])));
  std::cerr << "usage: mavlink_crosscheck_tool check FILE | generate FILE N SEED\n";
  return 2;
}
