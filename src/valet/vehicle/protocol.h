#pragma once
// The binary serial protocol between the host and the car's microcontroller
// (docs/vehicle-protocol.md). Portable C++: no OS calls, no exceptions, no heap, so the same
// code builds for the board; the parser takes one byte at a time and resynchronizes after
// garbage, truncated or corrupted frames.
//
// Frame: 0xA5 | LEN | TYPE | SEQ | PAYLOAD[LEN] | CRC16 (little endian)
// CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor) over LEN..PAYLOAD.
// Multi-byte payload fields are little endian.
#include <cstddef>
#include <cstdint>

namespace valet::vehicle::link {

constexpr std::uint8_t kStart = 0xA5;
constexpr std::size_t kMaxPayload = 32;
constexpr std::size_t kOverhead = 6;  // start, len, type, seq, crc x2
constexpr std::size_t kMaxFrame = kMaxPayload + kOverhead;

enum class MsgType : std::uint8_t {
  kCommand = 0x01,    // host → board
  kHeartbeat = 0x02,  // host → board
  kStatus = 0x81,     // board → host
  kAck = 0x82,        // board → host
};

// Gear codes on the wire.
enum class WireGear : std::uint8_t { kPark = 0, kReverse = 1, kNeutral = 2, kForward = 3 };

struct CommandMsg {                // 6 bytes
  std::int16_t steering_mrad = 0;  // road-wheel angle, left positive
  std::uint16_t speed_mm_s = 0;    // magnitude; direction from the gear
  WireGear gear = WireGear::kPark;
  std::uint8_t brake = 0;  // 0..255 → 0..1
};

struct HeartbeatMsg {  // 4 bytes
  std::uint32_t host_time_ms = 0;
};

// Status flags.
constexpr std::uint8_t kFlagFault = 0x01;
constexpr std::uint8_t kFlagBoardTimeout = 0x02;  // the board braked: no command for too long
constexpr std::uint8_t kFlagEstop = 0x04;
constexpr std::uint8_t kFlagManual = 0x08;

struct StatusMsg {              // 15 bytes
  std::int16_t speed_mm_s = 0;  // signed, negative reversing
  std::int16_t steering_mrad = 0;
  WireGear gear = WireGear::kPark;
  std::uint8_t flags = 0;
  std::uint32_t odometer_mm = 0;
  std::uint32_t board_time_ms = 0;
  std::uint8_t last_command_seq = 0;
};

enum class AckResult : std::uint8_t { kOk = 0, kRejected = 1, kUnknownType = 2 };

struct AckMsg {          // 3 bytes
  std::uint8_t seq = 0;  // of the acknowledged frame
  MsgType type = MsgType::kCommand;
  AckResult result = AckResult::kOk;
};

struct Frame {
  MsgType type = MsgType::kCommand;
  std::uint8_t seq = 0;
  std::uint8_t len = 0;
  std::uint8_t payload[kMaxPayload] = {};
};

// The payload length of a known message type, -1 for unknown types.
constexpr int payload_length(MsgType t) {
  switch (t) {
    case MsgType::kCommand:
      return 6;
    case MsgType::kHeartbeat:
      return 4;
    case MsgType::kStatus:
      return 15;
    case MsgType::kAck:
      return 3;
  }
  return -1;
}

std::uint16_t crc16_ccitt_false(const std::uint8_t* data, std::size_t n,
                                std::uint16_t crc = 0xFFFF);

// Encoders write one whole frame into `out` (capacity `cap`) and return its size, 0 if it does
// not fit.
std::size_t encode(const CommandMsg& m, std::uint8_t seq, std::uint8_t* out, std::size_t cap);
std::size_t encode(const HeartbeatMsg& m, std::uint8_t seq, std::uint8_t* out, std::size_t cap);
std::size_t encode(const StatusMsg& m, std::uint8_t seq, std::uint8_t* out, std::size_t cap);
std::size_t encode(const AckMsg& m, std::uint8_t seq, std::uint8_t* out, std::size_t cap);

// Decoders check the type and the exact payload length.
bool decode(const Frame& f, CommandMsg* m);
bool decode(const Frame& f, HeartbeatMsg* m);
bool decode(const Frame& f, StatusMsg* m);
bool decode(const Frame& f, AckMsg* m);

struct ParserStats {
  std::uint32_t frames = 0, crc_errors = 0, length_errors = 0, skipped_bytes = 0;
};

// Byte-at-a-time frame parser. After a bad CRC it rescans the bytes after the false start, so a
// real frame that began inside a corrupted or truncated one is still found.
class FrameParser {
 public:
  // Feeds one byte; calls sink(const Frame&) for every frame it completes (possibly several
  // when a rescan finds them).
  template <typename Sink>
  void push(std::uint8_t byte, Sink&& sink) {
    std::uint8_t replay[kMaxFrame];
    std::size_t replay_n = 0;
    step(byte, replay, &replay_n, sink);
    // Replayed bytes may hold further false starts; each round consumes at least one byte.
    while (replay_n > 0) {
      std::uint8_t again[kMaxFrame];
      const std::size_t n = replay_n;
      for (std::size_t i = 0; i < n; ++i) again[i] = replay[i];
      replay_n = 0;
      for (std::size_t i = 0; i < n; ++i) {
        if (replay_n == 0) {
          step(again[i], replay, &replay_n, sink);
        } else {
          // A rescan began mid-way: queue the rest behind it.
          replay[replay_n++] = again[i];
        }
      }
    }
  }
  const ParserStats& stats() const { return stats_; }
  void reset() { state_ = State::kHunt; }

 private:
  enum class State { kHunt, kLen, kType, kSeq, kPayload, kCrc0, kCrc1 };

  template <typename Sink>
  void step(std::uint8_t b, std::uint8_t* replay, std::size_t* replay_n, Sink&& sink) {
    switch (state_) {
      case State::kHunt:
        if (b == kStart) {
          state_ = State::kLen;
          raw_n_ = 0;
        } else {
          ++stats_.skipped_bytes;
        }
        return;
      case State::kLen:
        if (b > kMaxPayload) {
          ++stats_.length_errors;
          state_ = State::kHunt;
          if (b == kStart) state_ = State::kLen;  // the bad length byte may start a frame
          return;
        }
        frame_.len = b;
        raw_[raw_n_++] = b;
        state_ = State::kType;
        return;
      case State::kType: {
        frame_.type = static_cast<MsgType>(b);
        raw_[raw_n_++] = b;
        // Known types have fixed lengths: a mismatch means a corrupted header, so look again
        // at once instead of swallowing the following frames as payload.
        const int want = payload_length(frame_.type);
        if (want >= 0 && want != frame_.len) {
          ++stats_.length_errors;
          state_ = State::kHunt;
          for (std::size_t i = 0; i < raw_n_; ++i) replay[(*replay_n)++] = raw_[i];
          return;
        }
        state_ = State::kSeq;
        return;
      }
      case State::kSeq:
        frame_.seq = b;
        raw_[raw_n_++] = b;
        pos_ = 0;
        state_ = frame_.len == 0 ? State::kCrc0 : State::kPayload;
        return;
      case State::kPayload:
        frame_.payload[pos_++] = b;
        raw_[raw_n_++] = b;
        if (pos_ == frame_.len) state_ = State::kCrc0;
        return;
      case State::kCrc0:
        crc_lo_ = b;
        raw_[raw_n_++] = b;
        state_ = State::kCrc1;
        return;
      case State::kCrc1: {
        raw_[raw_n_++] = b;
        const std::uint16_t got = static_cast<std::uint16_t>(crc_lo_ | (b << 8));
        state_ = State::kHunt;
        if (crc16_ccitt_false(raw_, 3u + frame_.len) == got) {
          ++stats_.frames;
          sink(static_cast<const Frame&>(frame_));
          return;
        }
        ++stats_.crc_errors;
        // Everything after the false start byte gets another look.
        for (std::size_t i = 0; i < raw_n_; ++i) replay[(*replay_n)++] = raw_[i];
        return;
      }
    }
  }

  State state_ = State::kHunt;
  Frame frame_;
  std::uint8_t raw_[kMaxFrame] = {};
  std::size_t raw_n_ = 0, pos_ = 0;
  std::uint8_t crc_lo_ = 0;
  ParserStats stats_;
};

// The board's side of the link: parses commands and heartbeats, acknowledges them, keeps the
// last command and brakes on its own when none arrived for `timeout_ms`. Portable, no heap.
class BoardEndpoint {
 public:
  explicit BoardEndpoint(std::uint32_t timeout_ms = 300, std::int16_t max_steer_mrad = 700,
                         std::uint16_t max_speed_mm_s = 3000)
      : timeout_ms_(timeout_ms), max_steer_(max_steer_mrad), max_speed_(max_speed_mm_s) {}

  // Feeds a received byte at board time `now_ms`; writes any reply frames to `out` (capacity
  // `cap`) and returns how many bytes it wrote.
  std::size_t on_byte(std::uint8_t b, std::uint32_t now_ms, std::uint8_t* out, std::size_t cap);
  // The status frame to send now (the caller's timer decides when); returns its size.
  std::size_t status(std::uint32_t now_ms, std::uint8_t* out, std::size_t cap);
  // The command in force: the last valid one, or a full brake after the timeout.
  CommandMsg active(std::uint32_t now_ms) const;
  // The vehicle's measured state, set by the board's sensors (or an emulator).
  void set_measured(std::int16_t speed_mm_s, std::int16_t steering_mrad, std::uint32_t odo_mm) {
    speed_ = speed_mm_s;
    steering_ = steering_mrad;
    odo_ = odo_mm;
  }
  const ParserStats& stats() const { return parser_.stats(); }
  std::uint32_t commands() const { return commands_; }

 private:
  FrameParser parser_;
  std::uint32_t timeout_ms_;
  std::int16_t max_steer_;
  std::uint16_t max_speed_;
  CommandMsg last_;
  bool have_command_ = false;
  std::uint32_t last_ms_ = 0, commands_ = 0;
  std::uint8_t last_seq_ = 0, tx_seq_ = 0;
  std::int16_t speed_ = 0, steering_ = 0;
  std::uint32_t odo_ = 0;
};

}  // namespace valet::vehicle::link
