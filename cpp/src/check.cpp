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

Index checked_product(const char* function, const char* argument,
                      std::initializer_list<Index> counts) {
  Index product = 1;
  bool negative = false, overflow = false;
  for (Index c : counts) {
    if (c < 0) negative = true;
    if (!negative && !overflow && __builtin_mul_overflow(product, c, &product)) overflow = true;
  }
  if (negative || overflow) {
    std::ostringstream got;
    const char* sep = "";
    for (Index c : counts) {
      got << sep << c;
      sep = " x ";
    }
    throw_invalid_argument(function, argument,
                           negative ? "non-negative sizes"
                                    : "sizes whose product fits in a 64-bit index (at most "
                                      "9223372036854775807 elements)",
                           negative ? "sizes " + got.str() : got.str() + ", which overflows");
  }
  return product;
}

std::string shape_str(Index rows, Index cols) {
  std::ostringstream s;
  s << "(" << rows << ", " << cols << ")";
  return s.str();
}

}  // namespace detail
}  // namespace rpdhmm
