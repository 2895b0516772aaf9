#pragma once
// One exception type for bad input: its message is the one line the user sees, naming the
// file, field or frame at fault. Programming errors stay asserts.
#include <stdexcept>
#include <string>

namespace valet {

class InputError : public std::runtime_error {
 public:
  explicit InputError(const std::string& what) : std::runtime_error(what) {}
};

}  // namespace valet
