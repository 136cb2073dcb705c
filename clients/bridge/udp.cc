#include "clients/bridge/udp.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "absl/strings/numbers.h"
#include "absl/strings/str_format.h"

namespace aloft::bridge {

namespace {

absl::StatusOr<sockaddr_in> Address(const std::string& host, int port) {
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  const std::string h = host == "localhost" ? "127.0.0.1" : host;
  if (inet_pton(AF_INET, h.c_str(), &a.sin_addr) != 1) {
    return absl::InvalidArgumentError(absl::StrFormat("'%s' is not an IPv4 address", host));
  }
  return a;
}

}  // namespace

absl::StatusOr<UdpPeer> ParsePeer(const std::string& text, bool allow_any_port) {
  const auto colon = text.rfind(':');
  int port = 0;
  if (colon == std::string::npos || !absl::SimpleAtoi(text.substr(colon + 1), &port) ||
      port < (allow_any_port ? 0 : 1) || port > 65535) {
    return absl::InvalidArgumentError(absl::StrFormat("'%s' is not host:port", text));
  }
  UdpPeer peer{text.substr(0, colon), port};
  if (absl::StatusOr<sockaddr_in> a = Address(peer.host, port); !a.ok()) return a.status();
  return peer;
}

absl::StatusOr<UdpSocket> UdpSocket::Bind(const std::string& host, int port) {
  absl::StatusOr<sockaddr_in> a = Address(host, port);
  if (!a.ok()) return a.status();
  const int fd = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return absl::UnavailableError(absl::StrFormat("socket: %s", std::strerror(errno)));
  // Room for a burst of sensor datagrams.
  const int buffer = 8 << 20;
  ::setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &buffer, sizeof(buffer));
  if (::bind(fd, reinterpret_cast<const sockaddr*>(&*a), sizeof(*a)) != 0) {
    const int e = errno;
    ::close(fd);
    return absl::UnavailableError(absl::StrFormat("cannot bind UDP %s:%d: %s", host, port, std::strerror(e)));
  }
  sockaddr_in bound{};
  socklen_t len = sizeof(bound);
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&bound), &len);
  return UdpSocket(fd, ntohs(bound.sin_port));
}

UdpSocket::UdpSocket(UdpSocket&& o) noexcept : fd_(o.fd_), port_(o.port_) { o.fd_ = -1; }

UdpSocket& UdpSocket::operator=(UdpSocket&& o) noexcept {
  if (this != &o) {
    if (fd_ >= 0) ::close(fd_);
    fd_ = o.fd_;
    port_ = o.port_;
    o.fd_ = -1;
  }
  return *this;
}

UdpSocket::~UdpSocket() {
  if (fd_ >= 0) ::close(fd_);
}

absl::Status UdpSocket::SendTo(const UdpPeer& peer, const std::uint8_t* data, std::size_t size) {
  absl::StatusOr<sockaddr_in> a = Address(peer.host, peer.port);
  if (!a.ok()) return a.status();
  const ssize_t n = ::sendto(fd_, data, size, 0, reinterpret_cast<const sockaddr*>(&*a), sizeof(*a));
  if (n < 0 || static_cast<std::size_t>(n) != size) {
    return absl::UnavailableError(absl::StrFormat("sendto %s:%d: %s", peer.host, peer.port, std::strerror(errno)));
  }
  return absl::OkStatus();
}

std::optional<std::vector<std::uint8_t>> UdpSocket::Receive(std::chrono::duration<double> timeout, UdpPeer* from) {
  pollfd p{fd_, POLLIN, 0};
  const int ms = static_cast<int>(std::max(0.0, timeout.count() * 1000.0));
  if (::poll(&p, 1, ms) <= 0 || (p.revents & POLLIN) == 0) return std::nullopt;
  std::vector<std::uint8_t> buffer(65536);
  sockaddr_in src{};
  socklen_t len = sizeof(src);
  const ssize_t n = ::recvfrom(fd_, buffer.data(), buffer.size(), 0, reinterpret_cast<sockaddr*>(&src), &len);
  if (n < 0) return std::nullopt;
  buffer.resize(static_cast<std::size_t>(n));
  if (from != nullptr) {
    char host[INET_ADDRSTRLEN] = {};
    ::inet_ntop(AF_INET, &src.sin_addr, host, sizeof(host));
    *from = {host, ntohs(src.sin_port)};
  }
  return buffer;
}

}  // namespace aloft::bridge
