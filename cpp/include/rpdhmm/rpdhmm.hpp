// rpdhmm/rpdhmm.hpp - everything of the rpdhmm C++ library (the CHOLMOD path,
// target rpdhmm::cholmod, has its own header rpdhmm/cholmod_generator.hpp).
#pragma once

#include "rpdhmm/banded.hpp"
#include "rpdhmm/check.hpp"
#include "rpdhmm/delta.hpp"
#include "rpdhmm/frames.hpp"
#include "rpdhmm/fwd.hpp"
#include "rpdhmm/generator.hpp"
#include "rpdhmm/hmm.hpp"
