#include "valet/vehicle/protocol.h"

namespace valet::vehicle::link {
namespace {

void put16(std::uint8_t* p, std::uint16_t v) {
  p[0] = static_cast<std::uint8_t>(v & 0xFF);
  p[1] = static_cast<std::uint8_t>(v >> 8);
}
void put32(std::uint8_t* p, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>((v >> (8 * i)) & 0xFF);
}
std::uint16_t get16(const std::uint8_t* p) {
  return static_cast<std::uint16_t>(p[0] | (p[1] << 8));
}
std::uint32_t get32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | (static_cast<std::uint32_t>(p[1]) << 8) |
         (static_cast<std::uint32_t>(p[2]) << 16) | (static_cast<std::uint32_t>(p[3]) << 24);
}

std::size_t frame(MsgType type, std::uint8_t seq, const std::uint8_t* payload, std::size_t len,
                  std::uint8_t* out, std::size_t cap) {
  if (len > kMaxPayload || cap < len + kOverhead) return 0;
  out[0] = kStart;
  out[1] = static_cast<std::uint8_t>(len);
  out[2] = static_cast<std::uint8_t>(type);
  out[3] = seq;
  for (std::size_t i = 0; i < len; ++i) out[4 + i] = payload[i];
  put16(out + 4 + len, crc16_ccitt_false(out + 1, 3 + len));
  return len + kOverhead;
}

bool check(const Frame& f, MsgType t, std::size_t len) { return f.type == t && f.len == len; }

}  // namespace

std::uint16_t crc16_ccitt_false(const std::uint8_t* data, std::size_t n, std::uint16_t crc) {
  for (std::size_t i = 0; i < n; ++i) {
    crc ^= static_cast<std::uint16_t>(data[i] << 8);
    for (int b = 0; b < 8; ++b) {
      crc = (crc & 0x8000) ? static_cast<std::uint16_t>((crc << 1) ^ 0x1021)
                           : static_cast<std::uint16_t>(crc << 1);
    }
  }
  return crc;
}

std::size_t encode(const CommandMsg& m, std::uint8_t seq, std::uint8_t* out, std::size_t cap) {
  std::uint8_t p[6];
  put16(p, static_cast<std::uint16_t>(m.steering_mrad));
  put16(p + 2, m.speed_mm_s);
  p[4] = static_cast<std::uint8_t>(m.gear);
  p[5] = m.brake;
  return frame(MsgType::kCommand, seq, p, sizeof p, out, cap);
}

std::size_t encode(const HeartbeatMsg& m, std::uint8_t seq, std::uint8_t* out, std::size_t cap) {
  std::uint8_t p[4];
  put32(p, m.host_time_ms);
  return frame(MsgType::kHeartbeat, seq, p, sizeof p, out, cap);
}

std::size_t encode(const StatusMsg& m, std::uint8_t seq, std::uint8_t* out, std::size_t cap) {
  std::uint8_t p[15];
  put16(p, static_cast<std::uint16_t>(m.speed_mm_s));
  put16(p + 2, static_cast<std::uint16_t>(m.steering_mrad));
  p[4] = static_cast<std::uint8_t>(m.gear);
  p[5] = m.flags;
  put32(p + 6, m.odometer_mm);
  put32(p + 10, m.board_time_ms);
  p[14] = m.last_command_seq;
  return frame(MsgType::kStatus, seq, p, sizeof p, out, cap);
}

std::size_t encode(const AckMsg& m, std::uint8_t seq, std::uint8_t* out, std::size_t cap) {
  const std::uint8_t p[3] = {m.seq, static_cast<std::uint8_t>(m.type),
                             static_cast<std::uint8_t>(m.result)};
  return frame(MsgType::kAck, seq, p, sizeof p, out, cap);
}

bool decode(const Frame& f, CommandMsg* m) {
  if (!check(f, MsgType::kCommand, 6) || f.payload[4] > 3) return false;
  m->steering_mrad = static_cast<std::int16_t>(get16(f.payload));
  m->speed_mm_s = get16(f.payload + 2);
  m->gear = static_cast<WireGear>(f.payload[4]);
  m->brake = f.payload[5];
  return true;
}

bool decode(const Frame& f, HeartbeatMsg* m) {
  if (!check(f, MsgType::kHeartbeat, 4)) return false;
  m->host_time_ms = get32(f.payload);
  return true;
}

bool decode(const Frame& f, StatusMsg* m) {
  if (!check(f, MsgType::kStatus, 15) || f.payload[4] > 3) return false;
  m->speed_mm_s = static_cast<std::int16_t>(get16(f.payload));
  m->steering_mrad = static_cast<std::int16_t>(get16(f.payload + 2));
  m->gear = static_cast<WireGear>(f.payload[4]);
  m->flags = f.payload[5];
  m->odometer_mm = get32(f.payload + 6);
  m->board_time_ms = get32(f.payload + 10);
  m->last_command_seq = f.payload[14];
  return true;
}

bool decode(const Frame& f, AckMsg* m) {
  if (!check(f, MsgType::kAck, 3) || f.payload[2] > 2) return false;
  m->seq = f.payload[0];
  m->type = static_cast<MsgType>(f.payload[1]);
  m->result = static_cast<AckResult>(f.payload[2]);
  return true;
}

std::size_t BoardEndpoint::on_byte(std::uint8_t b, std::uint32_t now_ms, std::uint8_t* out,
                                   std::size_t cap) {
  std::size_t written = 0;
  parser_.push(b, [&](const Frame& f) {
    AckMsg ack;
    ack.seq = f.seq;
    ack.type = f.type;
    CommandMsg c;
    HeartbeatMsg h;
    if (f.type == MsgType::kCommand) {
      const bool ok = decode(f, &c) && c.steering_mrad <= max_steer_ &&
                      c.steering_mrad >= -max_steer_ && c.speed_mm_s <= max_speed_;
      ack.result = ok ? AckResult::kOk : AckResult::kRejected;
      if (ok) {
        last_ = c;
        have_command_ = true;
        last_ms_ = now_ms;
        last_seq_ = f.seq;
        ++commands_;
      }
    } else if (f.type == MsgType::kHeartbeat) {
      ack.result = decode(f, &h) ? AckResult::kOk : AckResult::kRejected;
    } else {
      ack.result = AckResult::kUnknownType;
    }
    written += encode(ack, tx_seq_++, out + written, cap - written);
  });
  return written;
}

CommandMsg BoardEndpoint::active(std::uint32_t now_ms) const {
  if (have_command_ && now_ms - last_ms_ <= timeout_ms_) return last_;
  CommandMsg brake;
  brake.gear = have_command_ ? last_.gear : WireGear::kPark;
  brake.brake = 255;
  brake.steering_mrad = have_command_ ? last_.steering_mrad : 0;
  return brake;
}

std::size_t BoardEndpoint::status(std::uint32_t now_ms, std::uint8_t* out, std::size_t cap) {
  StatusMsg s;
  s.speed_mm_s = speed_;
  s.steering_mrad = steering_;
  s.gear = active(now_ms).gear;
  s.flags = (have_command_ && now_ms - last_ms_ > timeout_ms_) ? kFlagBoardTimeout : 0;
  s.odometer_mm = odo_;
  s.board_time_ms = now_ms;
  s.last_command_seq = last_seq_;
  return encode(s, tx_seq_++, out, cap);
}

}  // namespace valet::vehicle::link
