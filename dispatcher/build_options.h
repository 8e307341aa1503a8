#pragma once
// OpenCL build options in one canonical spelling. Kernels are specialised by -D defines, and the
// program cache keys on the option string, so two spellings of one variant (another order,
// "-D X" for "-DX=1", 0.5 for 0.50) would compile it twice; building every string here, and
// reading any other through parse(), gives each variant one key.

#include <concepts>
#include <map>
#include <string>
#include <string_view>
#include <vector>

namespace tierflow {

class BuildOptions {
  public:
    /// -DNAME=VALUE. A later define of the same name replaces the earlier one, as it would on a
    /// compiler's command line.
    BuildOptions &define(std::string_view name, bool value);  ///< 1 or 0
    template <std::integral T>
        requires(!std::same_as<T, bool>)
    BuildOptions &define(std::string_view name, T value) {
        return defineSpelled(name, std::to_string(value));
    }
    /// Shortest decimal that reads back as the same float, with an f suffix ("0.5f", "3.0f",
    /// "1e-07f"); a non-finite value throws std::invalid_argument (it has no literal).
    BuildOptions &define(std::string_view name, float value);
    /// The same for double, without a suffix.
    BuildOptions &define(std::string_view name, double value);
    /// The value as written: a token such as another macro's name.
    BuildOptions &define(std::string_view name, std::string_view value);
    BuildOptions &define(std::string_view name, const char *value) { return define(name, std::string_view(value)); }
    /// An option that is not a define (-cl-fast-relaxed-math, -I dir); flags keep their order.
    BuildOptions &flag(std::string_view text);
    /// Everything in `other`, its defines replacing same-named ones here.
    BuildOptions &add(const BuildOptions &other);

    /// Flags in the order given, then the defines sorted by name, single spaces between.
    std::string str() const;
    bool empty() const { return flags_.empty() && defines_.empty(); }

    /// Reads an option string written by hand: "-DNAME=VALUE", "-DNAME" (value 1), "-D NAME=VALUE";
    /// every other token is a flag, "-I dir" one flag with its argument.
    static BuildOptions parse(std::string_view options);

  private:
    BuildOptions &defineSpelled(std::string_view name, std::string value);

    std::vector<std::string> flags_;
    std::map<std::string, std::string, std::less<>> defines_;
};

/// parse(options).str(): the key under which the program cache stores a hand-written string.
std::string canonicalBuildOptions(std::string_view options);

}  // namespace tierflow
