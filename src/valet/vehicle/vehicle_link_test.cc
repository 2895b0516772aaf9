#include <gtest/gtest.h>

#include <fcntl.h>
#include <poll.h>
#include <stdlib.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <cstring>
#include <thread>
#include <vector>

#include "valet/vehicle/protocol.h"
#include "valet/vehicle/serial_link.h"

namespace valet::vehicle {
namespace {

using namespace link;  // NOLINT

std::vector<std::uint8_t> command_frame(std::int16_t steer, std::uint16_t speed, std::uint8_t seq) {
  CommandMsg c;
  c.steering_mrad = steer;
  c.speed_mm_s = speed;
  c.gear = WireGear::kForward;
  c.brake = 0;
  std::uint8_t buf[kMaxFrame];
  const std::size_t n = encode(c, seq, buf, sizeof buf);
  return {buf, buf + n};
}

std::vector<Frame> parse_all(FrameParser& p, const std::vector<std::uint8_t>& bytes) {
  std::vector<Frame> out;
  for (std::uint8_t b : bytes) p.push(b, [&](const Frame& f) { out.push_back(f); });
  return out;
}

TEST(Protocol, CrcIsCcittFalse) {
  const char* check = "123456789";
  EXPECT_EQ(crc16_ccitt_false(reinterpret_cast<const std::uint8_t*>(check), 9), 0x29B1);
}

TEST(Protocol, EveryMessageRoundTrips) {
  std::uint8_t buf[kMaxFrame];
  FrameParser p;
  std::vector<Frame> got;
  auto feed = [&](std::size_t n) {
    for (std::size_t i = 0; i < n; ++i) p.push(buf[i], [&](const Frame& f) { got.push_back(f); });
  };
  CommandMsg c{-321, 1500, WireGear::kReverse, 200};
  feed(encode(c, 7, buf, sizeof buf));
  HeartbeatMsg h{123456789u};
  feed(encode(h, 8, buf, sizeof buf));
  StatusMsg s{-250, 100, WireGear::kReverse, kFlagBoardTimeout, 987654u, 4000000000u, 7};
  feed(encode(s, 9, buf, sizeof buf));
  AckMsg a{7, MsgType::kCommand, AckResult::kRejected};
  feed(encode(a, 10, buf, sizeof buf));
  ASSERT_EQ(got.size(), 4u);
  CommandMsg c2;
  ASSERT_TRUE(decode(got[0], &c2));
  EXPECT_EQ(got[0].seq, 7);
  EXPECT_EQ(c2.steering_mrad, -321);
  EXPECT_EQ(c2.speed_mm_s, 1500);
  EXPECT_EQ(c2.gear, WireGear::kReverse);
  EXPECT_EQ(c2.brake, 200);
  HeartbeatMsg h2;
  ASSERT_TRUE(decode(got[1], &h2));
  EXPECT_EQ(h2.host_time_ms, 123456789u);
  StatusMsg s2;
  ASSERT_TRUE(decode(got[2], &s2));
  EXPECT_EQ(s2.speed_mm_s, -250);
  EXPECT_EQ(s2.odometer_mm, 987654u);
  EXPECT_EQ(s2.board_time_ms, 4000000000u);
  EXPECT_EQ(s2.flags, kFlagBoardTimeout);
  AckMsg a2;
  ASSERT_TRUE(decode(got[3], &a2));
  EXPECT_EQ(a2.result, AckResult::kRejected);
  EXPECT_FALSE(decode(got[3], &c2));    // wrong type
  EXPECT_EQ(encode(c, 0, buf, 5), 0u);  // does not fit
}

TEST(Protocol, CorruptedFrameIsDroppedAndTheNextOneParsed) {
  for (std::size_t pos = 1; pos < 12; ++pos) {  // every byte after the start, incl. the CRC
    FrameParser p;
    auto bad = command_frame(100, 200, 1);
    bad[pos] ^= 0x10;
    auto bytes = bad;
    const auto good = command_frame(-50, 300, 2);
    bytes.insert(bytes.end(), good.begin(), good.end());
    const auto frames = parse_all(p, bytes);
    ASSERT_EQ(frames.size(), 1u) << pos;
    EXPECT_EQ(frames[0].seq, 2);
    EXPECT_GE(p.stats().crc_errors + p.stats().length_errors, 1u);
  }
}

TEST(Protocol, TruncatedFrameFollowedByAFullOne) {
  for (std::size_t cut = 1; cut < 12; ++cut) {
    FrameParser p;
    auto first = command_frame(100, 200, 1);
    std::vector<std::uint8_t> bytes(first.begin(), first.begin() + static_cast<long>(cut));
    const auto good = command_frame(-50, 300, 2);
    bytes.insert(bytes.end(), good.begin(), good.end());
    const auto again = command_frame(7, 8, 3);
    bytes.insert(bytes.end(), again.begin(), again.end());
    const auto frames = parse_all(p, bytes);
    // The real frame began inside the truncated one: the rescan must still find it.
    ASSERT_GE(frames.size(), 1u) << cut;
    EXPECT_EQ(frames.back().seq, 3) << cut;
    bool saw2 = false;
    for (const auto& f : frames) saw2 |= f.seq == 2;
    EXPECT_TRUE(saw2) << cut;
  }
}

TEST(Protocol, ConcatenatedFramesAndGarbage) {
  FrameParser p;
  std::vector<std::uint8_t> bytes{0x00, kStart, 0xFF, kStart, 0x03, 0x13, kStart};
  for (std::uint8_t s = 0; s < 5; ++s) {
    const auto f = command_frame(s, s, s);
    bytes.insert(bytes.end(), f.begin(), f.end());
  }
  bytes.push_back(0x42);
  const auto frames = parse_all(p, bytes);
  ASSERT_EQ(frames.size(), 5u);
  for (std::uint8_t s = 0; s < 5; ++s) EXPECT_EQ(frames[s].seq, s);
}

TEST(Protocol, RandomNoiseNeverHidesFramesForLong) {
  std::srand(5);
  FrameParser p;
  int sent = 0;
  std::vector<std::uint8_t> bytes;
  for (int k = 0; k < 200; ++k) {
    const int junk = std::rand() % 20;
    for (int j = 0; j < junk; ++j) bytes.push_back(static_cast<std::uint8_t>(std::rand()));
    const auto f = command_frame(static_cast<std::int16_t>(k), 1, static_cast<std::uint8_t>(k));
    bytes.insert(bytes.end(), f.begin(), f.end());
    ++sent;
  }
  const auto frames = parse_all(p, bytes);
  // Junk can swallow a frame only by forming a valid-looking header around it; rare.
  EXPECT_GE(static_cast<int>(frames.size()), sent * 95 / 100);
}

TEST(Board, AcknowledgesValidatesAndTimesOut) {
  BoardEndpoint board(300, 700, 3000);
  std::uint8_t out[64];
  FrameParser host;
  std::vector<Frame> replies;
  auto feed = [&](const std::vector<std::uint8_t>& bytes, std::uint32_t t) {
    for (std::uint8_t b : bytes) {
      const std::size_t n = board.on_byte(b, t, out, sizeof out);
      for (std::size_t i = 0; i < n; ++i)
        host.push(out[i], [&](const Frame& f) { replies.push_back(f); });
    }
  };
  feed(command_frame(100, 500, 1), 0);
  feed(command_frame(2000, 500, 2), 10);  // steering out of range
  ASSERT_EQ(replies.size(), 2u);
  AckMsg a;
  ASSERT_TRUE(decode(replies[0], &a));
  EXPECT_EQ(a.seq, 1);
  EXPECT_EQ(a.result, AckResult::kOk);
  ASSERT_TRUE(decode(replies[1], &a));
  EXPECT_EQ(a.result, AckResult::kRejected);
  EXPECT_EQ(board.active(200).speed_mm_s, 500);
  EXPECT_EQ(board.active(200).brake, 0);
  EXPECT_EQ(board.active(301).brake, 255);  // the board's own timeout
  const std::size_t n = board.status(301, out, sizeof out);
  Frame sf;
  FrameParser sp;
  for (std::size_t i = 0; i < n; ++i) sp.push(out[i], [&](const Frame& f) { sf = f; });
  StatusMsg s;
  ASSERT_TRUE(decode(sf, &s));
  EXPECT_EQ(s.flags & kFlagBoardTimeout, kFlagBoardTimeout);
  EXPECT_EQ(s.last_command_seq, 1);
}

// A transport that records what the host writes and replays nothing.
class MemoryTransport : public Transport {
 public:
  bool write(const std::uint8_t* d, std::size_t n, int) override {
    written.insert(written.end(), d, d + n);
    return true;
  }
  long read(std::uint8_t*, std::size_t, int) override { return 0; }
  std::vector<std::uint8_t> written;
};

TEST(Watchdog, BrakesWhenNoFreshCommandFor200ms) {
  double now = 10.0;
  MemoryTransport tr;
  SerialVehicle car(
      tr, [&now] { return now; }, 0.2);
  car.service();  // nothing sent yet: not armed, no brake
  EXPECT_TRUE(tr.written.empty());
  VehicleCommand c;
  c.speed = 0.8;
  c.steering = 0.1;
  c.gear = Gear::kForward;
  car.send(c);
  const std::size_t after_cmd = tr.written.size();
  now = 10.19;
  car.service();
  EXPECT_EQ(tr.written.size(), after_cmd);  // 190 ms: still fresh
  EXPECT_FALSE(car.braking());
  now = 10.21;
  car.service();
  ASSERT_GT(tr.written.size(), after_cmd);
  EXPECT_TRUE(car.braking());
  FrameParser p;
  std::vector<Frame> frames;
  for (std::uint8_t b : tr.written) p.push(b, [&](const Frame& f) { frames.push_back(f); });
  ASSERT_EQ(frames.size(), 2u);
  CommandMsg brake;
  ASSERT_TRUE(decode(frames[1], &brake));
  EXPECT_EQ(brake.brake, 255);
  EXPECT_EQ(brake.speed_mm_s, 0);
  EXPECT_EQ(brake.gear, WireGear::kForward);
  EXPECT_EQ(car.stats().watchdog_brakes, 1u);
  // A brake is not a fresh command: it keeps braking until the controller sends again.
  now = 10.25;
  car.service();
  EXPECT_EQ(car.stats().watchdog_brakes, 2u);
  car.send(c);
  now = 10.3;
  car.service();
  EXPECT_FALSE(car.braking());
  EXPECT_EQ(car.stats().watchdog_brakes, 2u);
}

// Board emulator on the master side of a pseudo-terminal: parses commands, acks, sends status.
class BoardEmulator {
 public:
  explicit BoardEmulator(int fd) : fd_(fd), thread_([this] { run(); }) {}
  ~BoardEmulator() {
    stop_ = true;
    thread_.join();
  }
  std::uint32_t commands() const { return commands_.load(); }
  std::uint32_t crc_errors() const { return crc_errors_.load(); }

 private:
  void run() {
    BoardEndpoint board(300, 700, 3000);
    std::uint8_t in[256], out[512];
    std::uint32_t t = 0, last_status = 0;
    while (!stop_) {
      pollfd p{fd_, POLLIN, 0};
      ::poll(&p, 1, 5);
      t += 5;  // board time: good enough for an emulator
      const ssize_t n = (p.revents & POLLIN) ? ::read(fd_, in, sizeof in) : 0;
      std::size_t w = 0;
      for (ssize_t i = 0; i < n; ++i) {
        w += board.on_byte(in[i], t, out + w, sizeof out - w);
        if (w > sizeof out - 64) break;
      }
      const CommandMsg a = board.active(t);
      // The emulated car reaches the commanded speed and steering at once.
      const std::int16_t v =
          a.brake ? 0
                  : static_cast<std::int16_t>(a.gear == WireGear::kReverse ? -a.speed_mm_s
                                                                           : a.speed_mm_s);
      board.set_measured(v, a.steering_mrad, 0);
      if (t - last_status >= 20) {
        w += board.status(t, out + w, sizeof out - w);
        last_status = t;
      }
      if (w > 0 && ::write(fd_, out, w) < 0) break;
      commands_ = board.commands();
      crc_errors_ = board.stats().crc_errors + board.stats().length_errors;
    }
  }
  int fd_;
  std::atomic<bool> stop_{false};
  std::atomic<std::uint32_t> commands_{0}, crc_errors_{0};
  std::thread thread_;
};

TEST(SerialLink, EndToEndOverAPseudoTerminal) {
  const int master = ::posix_openpt(O_RDWR | O_NOCTTY);
  ASSERT_GE(master, 0);
  ASSERT_EQ(::grantpt(master), 0);
  ASSERT_EQ(::unlockpt(master), 0);
  const std::string slave_name = ::ptsname(master);
  // The master side also in raw mode, so bytes pass unchanged.
  SerialPort master_port(master);
  SerialPort port(slave_name);
  BoardEmulator board(master);
  SerialVehicle car(port);

  // Garbage and a truncated frame first: the board must resynchronize.
  const std::uint8_t junk[] = {0x13, kStart, 0x06, 0x01, 0x00, 0x10, kStart, 0x02};
  ASSERT_TRUE(port.write(junk, sizeof junk, 100));
  auto bad = command_frame(1, 1, 200);
  bad[6] ^= 0xFF;  // corrupted
  ASSERT_TRUE(port.write(bad.data(), bad.size(), 100));

  VehicleCommand c;
  c.steering = -0.25;
  c.speed = 0.6;
  c.gear = Gear::kReverse;
  car.send(c);
  const std::uint8_t seq = car.last_command_seq();
  const double deadline = monotonic_seconds() + 5.0;
  while (monotonic_seconds() < deadline) {
    car.service(10);
    car.send(c);  // keep the watchdog fed like a control loop
    const auto s = car.state();
    if (car.acknowledged(seq) && std::abs(s.speed + 0.6) < 1e-9 && s.gear == Gear::kReverse) break;
  }
  EXPECT_TRUE(car.acknowledged(seq));
  const VehicleState s = car.state();
  EXPECT_NEAR(s.speed, -0.6, 1e-9);
  EXPECT_NEAR(s.steering, -0.25, 1e-9);
  EXPECT_EQ(s.gear, Gear::kReverse);
  EXPECT_FALSE(s.fault);
  EXPECT_GE(board.crc_errors(), 1u);
  EXPECT_GE(board.commands(), 1u);
  const LinkStats st = car.stats();
  EXPECT_GT(st.statuses, 0u);
  EXPECT_EQ(st.parser.crc_errors, 0u);
  EXPECT_EQ(st.rejected, 0u);
  master_port.fd();  // the emulator's thread ends before the port closes (declaration order)
}

}  // namespace
}  // namespace valet::vehicle
