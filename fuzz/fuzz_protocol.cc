// libFuzzer target for the serial protocol: the host's frame parser and decoders, and the
// board's endpoint, on arbitrary bytes. Nothing may crash or overrun; every reply fits.
#include <cstddef>
#include <cstdint>

#include "valet/vehicle/protocol.h"

using namespace valet::vehicle::link;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  FrameParser parser;
  for (std::size_t i = 0; i < size; ++i) {
    parser.push(data[i], [](const Frame& f) {
      CommandMsg c;
      HeartbeatMsg h;
      StatusMsg s;
      AckMsg a;
      decode(f, &c);
      decode(f, &h);
      decode(f, &s);
      decode(f, &a);
    });
  }
  BoardEndpoint board;
  std::uint8_t out[4 * kMaxFrame];
  for (std::size_t i = 0; i < size; ++i) {
    const std::size_t n =
        board.on_byte(data[i], static_cast<std::uint32_t>(i * 7), out, sizeof out);
    if (n > sizeof out) __builtin_trap();
  }
  board.active(static_cast<std::uint32_t>(size * 7));
  return 0;
}
