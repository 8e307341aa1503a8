#include "dispatcher/build_options.h"

#include <charconv>
#include <cmath>
#include <stdexcept>

namespace tierflow {

namespace {

bool isSpace(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\f' || c == '\v'; }

bool hasSpace(std::string_view text) {
    for (char c : text)
        if (isSpace(c)) return true;
    return false;
}

/// Shortest round-trip decimal, made a floating literal: "3" would be an int in OpenCL C.
template <typename Real>
std::string floatingLiteral(std::string_view name, Real value) {
    if (!std::isfinite(value))
        throw std::invalid_argument("build option " + std::string(name) + ": a non-finite value has no literal");
    char buffer[64];
    const auto result = std::to_chars(buffer, buffer + sizeof buffer, value);
    std::string text(buffer, result.ptr);
    if (text.find_first_of(".e") == std::string::npos) text += ".0";
    return text;
}

}  // namespace

BuildOptions &BuildOptions::defineSpelled(std::string_view name, std::string value) {
    if (name.empty() || hasSpace(name) || name.find('=') != std::string_view::npos)
        throw std::invalid_argument("build option: '" + std::string(name) + "' is not a macro name");
    if (hasSpace(value))
        throw std::invalid_argument("build option " + std::string(name) + ": value '" + value + "' holds a space");
    defines_.insert_or_assign(std::string(name), std::move(value));
    return *this;
}

BuildOptions &BuildOptions::define(std::string_view name, bool value) { return defineSpelled(name, value ? "1" : "0"); }

BuildOptions &BuildOptions::define(std::string_view name, float value) {
    return defineSpelled(name, floatingLiteral(name, value) + "f");
}

BuildOptions &BuildOptions::define(std::string_view name, double value) {
    return defineSpelled(name, floatingLiteral(name, value));
}

BuildOptions &BuildOptions::define(std::string_view name, std::string_view value) {
    return defineSpelled(name, std::string(value));
}

BuildOptions &BuildOptions::flag(std::string_view text) {
    if (text.empty()) throw std::invalid_argument("build option: an empty flag");
    flags_.emplace_back(text);
    return *this;
}

BuildOptions &BuildOptions::add(const BuildOptions &other) {
    flags_.insert(flags_.end(), other.flags_.begin(), other.flags_.end());
    for (const auto &[name, value] : other.defines_) defines_.insert_or_assign(name, value);
    return *this;
}

std::string BuildOptions::str() const {
    std::string text;
    auto append = [&text](std::string_view piece) {
        if (!text.empty()) text += ' ';
        text += piece;
    };
    for (const std::string &flag : flags_) append(flag);
    for (const auto &[name, value] : defines_) append("-D" + name + "=" + value);
    return text;
}

BuildOptions BuildOptions::parse(std::string_view options) {
    std::vector<std::string_view> tokens;
    for (size_t i = 0; i < options.size();) {
        if (isSpace(options[i])) {
            ++i;
            continue;
        }
        size_t end = i;
        while (end < options.size() && !isSpace(options[end])) ++end;
        tokens.push_back(options.substr(i, end - i));
        i = end;
    }
    BuildOptions parsed;
    for (size_t t = 0; t < tokens.size(); ++t) {
        std::string_view token = tokens[t];
        if ((token == "-D" || token == "-I") && t + 1 < tokens.size()) {
            if (token == "-I") {
                parsed.flag("-I " + std::string(tokens[++t]));
                continue;
            }
            token = tokens[++t];
        } else if (token.starts_with("-D") && token.size() > 2) {
            token.remove_prefix(2);
        } else {
            parsed.flag(token);
            continue;
        }
        const size_t equals = token.find('=');
        if (equals == std::string_view::npos)
            parsed.defineSpelled(token, "1");  // -DNAME means NAME=1 to the compiler
        else
            parsed.defineSpelled(token.substr(0, equals), std::string(token.substr(equals + 1)));
    }
    return parsed;
}

std::string canonicalBuildOptions(std::string_view options) { return BuildOptions::parse(options).str(); }

}  // namespace tierflow
