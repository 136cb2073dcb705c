// A UDP socket for the bridge's and the simulator's links (MAVLink, the
// simulator's sensor stream): IPv4, datagrams, receive with a timeout.
#pragma once

#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace aloft::bridge {

struct UdpPeer {
  std::string host;
  int port = 0;
  bool operator==(const UdpPeer& o) const { return host == o.host && port == o.port; }
};

// "host:port" (host an IPv4 address or "localhost"; port 0, to bind any
// free port, only when allow_any_port).
absl::StatusOr<UdpPeer> ParsePeer(const std::string& text, bool allow_any_port = false);

class UdpSocket {
 public:
  // Binds host:port (port 0: any free port). UNAVAILABLE when it cannot.
  static absl::StatusOr<UdpSocket> Bind(const std::string& host, int port);
  UdpSocket(UdpSocket&& other) noexcept;
  UdpSocket& operator=(UdpSocket&& other) noexcept;
  UdpSocket(const UdpSocket&) = delete;
  UdpSocket& operator=(const UdpSocket&) = delete;
  ~UdpSocket();

  int port() const { return port_; }
  absl::Status SendTo(const UdpPeer& peer, const std::uint8_t* data, std::size_t size);
  absl::Status SendTo(const UdpPeer& peer, const std::vector<std::uint8_t>& data) {
    return SendTo(peer, data.data(), data.size());
  }
  // One datagram, waiting at most `timeout` (0: only what is there).
  // nullopt when none came.
  std::optional<std::vector<std::uint8_t>> Receive(std::chrono::duration<double> timeout, UdpPeer* from = nullptr);

 private:
  UdpSocket(int fd, int port) : fd_(fd), port_(port) {}
  int fd_ = -1;
  int port_ = 0;
};

}  // namespace aloft::bridge
