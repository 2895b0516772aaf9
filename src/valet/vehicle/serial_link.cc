#include "valet/vehicle/serial_link.h"

#include <fcntl.h>
#include <poll.h>
#include <termios.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>

#include "valet/common/error.h"

namespace valet::vehicle {
namespace {

speed_t baud_constant(int baud) {
  switch (baud) {
    case 9600:
      return B9600;
    case 19200:
      return B19200;
    case 38400:
      return B38400;
    case 57600:
      return B57600;
    case 115200:
      return B115200;
    case 230400:
      return B230400;
    case 460800:
      return B460800;
    case 921600:
      return B921600;
    default:
      return 0;
  }
}

}  // namespace

double monotonic_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

SerialPort::SerialPort(const std::string& device, int baud) {
  fd_ = ::open(device.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK);
  if (fd_ < 0) throw InputError(device + ": cannot open: " + std::strerror(errno));
  configure(baud, device);
}

SerialPort::SerialPort(int fd, int baud) : fd_(fd) {
  ::fcntl(fd_, F_SETFL, ::fcntl(fd_, F_GETFL) | O_NONBLOCK);
  configure(baud, "fd " + std::to_string(fd));
}

SerialPort::~SerialPort() {
  if (fd_ >= 0) ::close(fd_);
}

void SerialPort::configure(int baud, const std::string& name) {
  const speed_t b = baud_constant(baud);
  if (b == 0) {
    ::close(fd_);
    fd_ = -1;
    throw InputError(name + ": unsupported baud rate " + std::to_string(baud));
  }
  termios t{};
  if (::tcgetattr(fd_, &t) != 0) {
    const std::string err = std::strerror(errno);
    ::close(fd_);
    fd_ = -1;
    throw InputError(name + ": not a terminal: " + err);
  }
  ::cfmakeraw(&t);
  t.c_cflag |= CLOCAL | CREAD;
  t.c_cflag &= ~(CSTOPB | PARENB | CRTSCTS);
  t.c_cc[VMIN] = 0;
  t.c_cc[VTIME] = 0;
  ::cfsetispeed(&t, b);
  ::cfsetospeed(&t, b);
  ::tcsetattr(fd_, TCSANOW, &t);
}

bool SerialPort::write(const std::uint8_t* data, std::size_t n, int timeout_ms) {
  const double deadline = monotonic_seconds() + timeout_ms / 1000.0;
  std::size_t done = 0;
  while (done < n) {
    const ssize_t w = ::write(fd_, data + done, n - done);
    if (w > 0) {
      done += static_cast<std::size_t>(w);
      continue;
    }
    if (w < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR) return false;
    const int left = static_cast<int>((deadline - monotonic_seconds()) * 1000.0);
    if (left <= 0) return false;
    pollfd p{fd_, POLLOUT, 0};
    ::poll(&p, 1, left);
  }
  return true;
}

long SerialPort::read(std::uint8_t* data, std::size_t cap, int timeout_ms) {
  pollfd p{fd_, POLLIN, 0};
  const int r = ::poll(&p, 1, std::max(0, timeout_ms));
  if (r < 0) return errno == EINTR ? 0 : -1;
  if (r == 0) return 0;
  if (p.revents & (POLLERR | POLLNVAL)) return -1;
  const ssize_t n = ::read(fd_, data, cap);
  if (n < 0) return (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) ? 0 : -1;
  return n;
}

link::CommandMsg to_wire(const VehicleCommand& c) {
  link::CommandMsg m;
  m.steering_mrad =
      static_cast<std::int16_t>(std::clamp(std::lround(c.steering * 1000.0), -32767L, 32767L));
  m.speed_mm_s =
      static_cast<std::uint16_t>(std::clamp(std::lround(std::abs(c.speed) * 1000.0), 0L, 65535L));
  switch (c.gear) {
    case Gear::kPark:
      m.gear = link::WireGear::kPark;
      break;
    case Gear::kReverse:
      m.gear = link::WireGear::kReverse;
      break;
    case Gear::kNeutral:
      m.gear = link::WireGear::kNeutral;
      break;
    case Gear::kForward:
      m.gear = link::WireGear::kForward;
      break;
  }
  m.brake = static_cast<std::uint8_t>(std::clamp(std::lround(c.brake * 255.0), 0L, 255L));
  return m;
}

Gear from_wire(link::WireGear g) {
  switch (g) {
    case link::WireGear::kPark:
      return Gear::kPark;
    case link::WireGear::kReverse:
      return Gear::kReverse;
    case link::WireGear::kNeutral:
      return Gear::kNeutral;
    case link::WireGear::kForward:
      return Gear::kForward;
  }
  return Gear::kPark;
}

SerialVehicle::SerialVehicle(Transport& transport, Watchdog::Clock clock, double timeout)
    : tr_(transport), dog_(std::move(clock), timeout) {}

bool SerialVehicle::write_frame(const std::uint8_t* buf, std::size_t n) {
  return tr_.write(buf, n, 50);
}

void SerialVehicle::send(const VehicleCommand& command) {
  std::uint8_t buf[link::kMaxFrame];
  std::lock_guard<std::mutex> lock(mu_);
  const std::uint8_t seq = seq_++;
  const std::size_t n = link::encode(to_wire(command), seq, buf, sizeof buf);
  acked_[seq] = false;
  if (write_frame(buf, n)) {
    last_ = command;
    last_cmd_seq_ = seq;
    ++stats_.commands_sent;
    dog_.fed();  // only a command that went out counts as fresh
    braking_ = false;
  }
}

void SerialVehicle::send_brake() {
  // Keep gear and steering, zero speed, full brake; this does not feed the watchdog.
  VehicleCommand b = last_;
  b.speed = 0.0;
  b.brake = 1.0;
  b.timestamp = dog_.now();
  std::uint8_t buf[link::kMaxFrame];
  const std::uint8_t seq = seq_++;
  const std::size_t n = link::encode(to_wire(b), seq, buf, sizeof buf);
  acked_[seq] = false;
  if (write_frame(buf, n)) ++stats_.watchdog_brakes;
  braking_ = true;
}

void SerialVehicle::heartbeat() {
  std::uint8_t buf[link::kMaxFrame];
  std::lock_guard<std::mutex> lock(mu_);
  link::HeartbeatMsg h;
  h.host_time_ms = static_cast<std::uint32_t>(std::fmod(dog_.now() * 1000.0, 4294967296.0));
  const std::uint8_t seq = seq_++;
  acked_[seq] = false;
  if (write_frame(buf, link::encode(h, seq, buf, sizeof buf))) ++stats_.heartbeats_sent;
}

void SerialVehicle::on_frame(const link::Frame& f) {
  link::AckMsg a;
  link::StatusMsg s;
  if (link::decode(f, &a)) {
    ++stats_.acks;
    if (a.result == link::AckResult::kOk) {
      acked_[a.seq] = true;
    } else {
      ++stats_.rejected;
    }
  } else if (link::decode(f, &s)) {
    ++stats_.statuses;
    state_.timestamp = dog_.now();
    state_.speed = s.speed_mm_s / 1000.0;
    state_.steering = s.steering_mrad / 1000.0;
    state_.gear = from_wire(s.gear);
    state_.odometer = s.odometer_mm / 1000.0;
    state_.fault = (s.flags & (link::kFlagFault | link::kFlagBoardTimeout | link::kFlagEstop)) != 0;
    state_.fault_reason = (s.flags & link::kFlagBoardTimeout) ? "board timeout"
                          : (s.flags & link::kFlagEstop)      ? "emergency stop"
                          : (s.flags & link::kFlagFault)      ? "board fault"
                                                              : "";
  }
}

void SerialVehicle::service(int timeout_ms) {
  std::uint8_t buf[256];
  const long n = tr_.read(buf, sizeof buf, timeout_ms);
  std::lock_guard<std::mutex> lock(mu_);
  for (long i = 0; i < n; ++i) {
    parser_.push(buf[i], [this](const link::Frame& f) { on_frame(f); });
  }
  // While starved, every call sends the brake again: a lost frame must not leave it rolling.
  if (dog_.expired()) send_brake();
}

VehicleState SerialVehicle::state() const {
  std::lock_guard<std::mutex> lock(mu_);
  return state_;
}

std::uint8_t SerialVehicle::last_command_seq() const {
  std::lock_guard<std::mutex> lock(mu_);
  return last_cmd_seq_;
}

bool SerialVehicle::acknowledged(std::uint8_t seq) const {
  std::lock_guard<std::mutex> lock(mu_);
  return acked_[seq];
}

LinkStats SerialVehicle::stats() const {
  std::lock_guard<std::mutex> lock(mu_);
  LinkStats s = stats_;
  s.parser = parser_.stats();
  return s;
}

}  // namespace valet::vehicle
