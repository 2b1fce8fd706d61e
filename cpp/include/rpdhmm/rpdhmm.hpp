// rpdhmm/rpdhmm.hpp - everything of the rpdhmm C++ library.
#pragma once

#include "rpdhmm/check.hpp"
#include "rpdhmm/delta.hpp"
#include "rpdhmm/frames.hpp"
#include "rpdhmm/fwd.hpp"
#include "rpdhmm/hmm.hpp"
