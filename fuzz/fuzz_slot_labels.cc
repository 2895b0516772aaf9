// libFuzzer target for slot label files (PS2.0-style labels and the detector's own JSON), and
// the perturbed copies' label transform run on what they read.
#include <cstddef>
#include <cstdint>

#include "fuzz_file.h"
#include "valet/common/error.h"
#include "valet/perception/perturb.h"
#include "valet/perception/slot_eval.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    const auto labels =
        valet::perception::read_slot_labels(valet::fuzz::scratch_file(data, size, ".json"));
    for (const auto& p : valet::perception::standard_perturbations()) {
      valet::perception::perturb_labels(labels, p, {600, 600});
    }
  } catch (const valet::InputError&) {
  }
  return 0;
}
