#include "rpdhmm/check.hpp"

#ifndef RPDHMM_VERSION_STRING
#define RPDHMM_VERSION_STRING "unknown"
#endif

namespace rpdhmm {

const char* version() { return RPDHMM_VERSION_STRING; }

namespace detail {

void throw_invalid_argument(const char* function, const char* argument, const std::string& expected,
                            const std::string& got) {
  std::string msg = "rpdhmm.";
  msg += function;
  msg += ": argument '";
  msg += argument;
  msg += "': expected ";
  msg += expected;
  msg += ", got ";
  msg += got;
  throw std::invalid_argument(msg);
}

std::string shape_str(Index rows, Index cols) {
  std::ostringstream s;
  s << "(" << rows << ", " << cols << ")";
  return s.str();
}

}  // namespace detail
}  // namespace rpdhmm
