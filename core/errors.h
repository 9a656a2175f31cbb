// errors.h: the two kinds of failure hexrefine reports.
//
// InputError: the user's input is wrong; the message names the problem and what to do.
// InternalError: the algorithm met a case it cannot handle; a bug to report.
#pragma once

#include <stdexcept>
#include <string>

namespace hexrefine {

struct InputError : std::runtime_error {
    using std::runtime_error::runtime_error;
};

struct InternalError : std::logic_error {
    using std::logic_error::logic_error;
};

}  // namespace hexrefine
