#pragma once
// The host side of the vehicle link: a POSIX serial port (termios, raw, non-blocking, with
// timeouts), and SerialVehicle, the second backend of VehicleInterface (the simulator is the
// first), with a watchdog that commands the brake when no fresh command has gone out for 200 ms.
#include <cstdint>
#include <functional>
#include <mutex>
#include <string>
#include <vector>

#include "valet/vehicle/command.h"
#include "valet/vehicle/protocol.h"

namespace valet::vehicle {

// A byte pipe; SerialPort is the real one, tests may use others.
class Transport {
 public:
  virtual ~Transport() = default;
  // Writes all bytes within timeout_ms; false on timeout or error.
  virtual bool write(const std::uint8_t* data, std::size_t n, int timeout_ms) = 0;
  // Reads what is available, waiting up to timeout_ms for the first byte; -1 on error.
  virtual long read(std::uint8_t* data, std::size_t cap, int timeout_ms) = 0;
};

class SerialPort : public Transport {
 public:
  // Opens and configures the port (8N1, raw, no flow control). Throws InputError naming the
  // device when it cannot.
  SerialPort(const std::string& device, int baud = 115200);
  // Adopts an open descriptor (e.g. a pseudo-terminal) and configures it the same way.
  explicit SerialPort(int fd, int baud = 115200);
  ~SerialPort() override;
  SerialPort(const SerialPort&) = delete;
  SerialPort& operator=(const SerialPort&) = delete;
  bool write(const std::uint8_t* data, std::size_t n, int timeout_ms) override;
  long read(std::uint8_t* data, std::size_t cap, int timeout_ms) override;
  int fd() const { return fd_; }

 private:
  void configure(int baud, const std::string& name);
  int fd_ = -1;
};

// Brakes when no fresh command went out for `timeout` seconds. The clock is injected, so the
// behaviour is testable without waiting.
class Watchdog {
 public:
  using Clock = std::function<double()>;  // seconds, monotonic
  explicit Watchdog(Clock clock, double timeout = 0.2)
      : clock_(std::move(clock)), timeout_(timeout) {}
  void fed() {
    last_ = clock_();
    armed_ = true;
  }
  // True when armed and starved: the caller must brake.
  bool expired() const { return armed_ && clock_() - last_ > timeout_; }
  double now() const { return clock_(); }

 private:
  Clock clock_;
  double timeout_;
  double last_ = 0.0;
  bool armed_ = false;
};

// A monotonic clock in seconds (steady_clock), the default for the real link.
double monotonic_seconds();

struct LinkStats {
  std::uint32_t commands_sent = 0, heartbeats_sent = 0, watchdog_brakes = 0;
  std::uint32_t acks = 0, rejected = 0, statuses = 0;
  link::ParserStats parser;
};

class SerialVehicle : public VehicleInterface {
 public:
  SerialVehicle(Transport& transport, Watchdog::Clock clock = monotonic_seconds,
                double watchdog_timeout = 0.2);
  // Sends the command frame and feeds the watchdog.
  void send(const VehicleCommand& command) override;
  VehicleState state() const override;
  // Reads and handles replies for up to timeout_ms, and brakes if the watchdog starved. Call it
  // from the control loop (or a thread) at least every 50 ms.
  void service(int timeout_ms = 0);
  void heartbeat();
  // Sequence number of the last command sent, and whether the board acknowledged it.
  std::uint8_t last_command_seq() const;
  bool acknowledged(std::uint8_t seq) const;
  LinkStats stats() const;
  bool braking() const { return braking_; }  // the watchdog has taken over

 private:
  bool write_frame(const std::uint8_t* buf, std::size_t n);
  void on_frame(const link::Frame& f);
  void send_brake();

  Transport& tr_;
  Watchdog dog_;
  mutable std::mutex mu_;
  link::FrameParser parser_;
  std::uint8_t seq_ = 0, last_cmd_seq_ = 0;
  std::vector<bool> acked_ = std::vector<bool>(256, false);
  VehicleCommand last_;
  VehicleState state_;
  LinkStats stats_;
  bool braking_ = false;
};

// VehicleCommand ↔ wire units.
link::CommandMsg to_wire(const VehicleCommand& c);
Gear from_wire(link::WireGear g);

}  // namespace valet::vehicle
