#pragma once
// The error for bad user input: a file that is corrupt, truncated or lies in its header, an
// unknown scene key, an absurd size, an invalid option. Its message is one line that names
// the file or option; the command-line tool prints it and exits non-zero.

#include <stdexcept>
#include <string>

namespace tierflow {

class InputError : public std::runtime_error {
  public:
    using std::runtime_error::runtime_error;
};

}  // namespace tierflow
