#pragma once
// The error for bad user input: a file that is corrupt, truncated or lies in its header, an
// unknown scene key, an absurd size, an invalid option. Its message is one line that names
// the file or option; the command-line tool prints it and exits non-zero.

#include <cctype>
#include <stdexcept>
#include <string>
#include <string_view>

namespace tierflow {

class InputError : public std::runtime_error {
  public:
    using std::runtime_error::runtime_error;
};

/// Text from an untrusted file quoted in an InputError: at most 60 characters and printable, so
/// that a newline in a header cannot forge a second line of output.
inline std::string printable(std::string_view text) {
    std::string out(text.substr(0, 60));
    if (text.size() > 60) out.replace(57, 3, "...");
    for (char &c : out)
        if (!std::isprint(static_cast<unsigned char>(c))) c = '?';
    return out;
}

}  // namespace tierflow
