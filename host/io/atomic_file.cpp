#include "host/io/atomic_file.h"

#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <climits>
#include <cstring>
#include <exception>
#include <fstream>
#include <system_error>

#include "host/core/input_error.h"

namespace tierflow {

namespace fs = std::filesystem;

namespace {

// The registry the signal handler reads. A handler may only call async-signal-safe functions, so
// it cannot take a lock, allocate or touch a std::string: each slot is a fixed C string with an
// atomic state, filled before it is marked live. 64 slots: tierflow has at most a handful of
// outputs open at once; a temporary that finds no slot is written all the same, unprotected.
enum SlotState : int { kFree = 0, kFilling = 1, kLive = 2 };
struct Slot {
    std::atomic<int> state{kFree};
    char path[PATH_MAX];
};
constexpr int kSlots = 64;
Slot slots[kSlots];

int registerTemporary(const fs::path &path) {
    const std::string &text = path.native();
    if (text.size() >= PATH_MAX) return -1;
    for (int i = 0; i < kSlots; ++i) {
        int expected = kFree;
        if (!slots[i].state.compare_exchange_strong(expected, kFilling)) continue;
        std::memcpy(slots[i].path, text.c_str(), text.size() + 1);
        slots[i].state.store(kLive);
        return i;
    }
    return -1;
}

void unregisterTemporary(int slot) {
    if (slot >= 0) slots[slot].state.store(kFree);
}

extern "C" void unlinkTemporariesAndDie(int signal) {
    const int savedErrno = errno;
    for (Slot &slot : slots)
        if (slot.state.load() == kLive) ::unlink(slot.path);
    errno = savedErrno;
    // The default action, so the parent sees death by this signal (shell status 128 + n), not an
    // exit code. The signal is blocked while its handler runs: raise() delivers it on return.
    ::signal(signal, SIG_DFL);
    ::raise(signal);
}

fs::path temporaryBeside(const fs::path &target) {
    // Beside the target, not in /tmp: rename is only atomic within one file system.
    fs::path name = target.stem();
    name += ".tmp-" + std::to_string(::getpid());
    name += target.extension();
    return target.parent_path() / name;
}

}  // namespace

std::string oneLine(std::string text) {
    std::replace(text.begin(), text.end(), '\n', ' ');
    return text;
}

TemporaryFile::TemporaryFile(fs::path target)
    : target_(std::move(target)), path_(temporaryBeside(target_)), slot_(registerTemporary(path_)) {}

TemporaryFile::~TemporaryFile() { discard(); }

void TemporaryFile::discard() {
    if (!live_) return;
    std::error_code ignored;
    fs::remove(path_, ignored);
    unregisterTemporary(slot_);
    live_ = false;
}

std::string TemporaryFile::commit() {
    std::error_code error;
    fs::rename(path_, target_, error);
    if (error) {
        discard();
        return error.message();
    }
    unregisterTemporary(slot_);
    live_ = false;
    return {};
}

void OutputBatch::add(std::unique_ptr<TemporaryFile> written, std::string failure) {
    files_.emplace_back(std::move(written), std::move(failure));
}

void OutputBatch::commit() {
    for (size_t i = 0; i < files_.size(); ++i) {
        const std::string error = files_[i].first->commit();
        if (error.empty()) continue;
        std::error_code ignored;
        for (size_t done = 0; done < i; ++done) fs::remove(files_[done].first->target(), ignored);
        const TemporaryFile &failed = *files_[i].first;
        throw InputError(failed.target().string() + ": " + files_[i].second + ": " + error);
    }
    files_.clear();
}

void writeAtomically(const fs::path &file, const std::string &failure,
                     const std::function<void(const fs::path &)> &writeTo, OutputBatch *batch) {
    auto temporary = std::make_unique<TemporaryFile>(file);
    try {
        writeTo(temporary->path());
    } catch (const std::exception &error) {
        temporary->discard();
        // A writer names the file it was given, the temporary: the user knows the target.
        std::string why = oneLine(error.what());
        const std::string named = temporary->path().string() + ": ";
        if (why.rfind(named, 0) == 0) why.erase(0, named.size());
        throw InputError(file.string() + ": " + (failure.empty() ? "" : failure + ": ") + why);
    }
    if (batch != nullptr) {
        batch->add(std::move(temporary), failure);
        return;
    }
    const std::string error = temporary->commit();
    if (!error.empty()) throw InputError(file.string() + ": " + failure + ": " + error);
}

void writeTextAtomically(const fs::path &file, const std::string &text, const std::string &what,
                         OutputBatch *batch) {
    writeAtomically(
        file, "cannot write " + what + " file",
        [&text](const fs::path &path) {
            std::ofstream stream(path, std::ios::binary | std::ios::trunc);
            if (stream) stream << text;
            if (stream) stream.close();
            if (!stream) throw std::runtime_error(errno != 0 ? std::strerror(errno) : "write failed");
        },
        batch);
}

void removeTemporariesOnSignals() {
    for (int signal : {SIGINT, SIGTERM}) {
        struct sigaction current {};
        if (::sigaction(signal, nullptr, &current) != 0 || current.sa_handler != SIG_DFL) continue;
        struct sigaction action {};
        action.sa_handler = unlinkTemporariesAndDie;
        sigemptyset(&action.sa_mask);
        ::sigaction(signal, &action, nullptr);
    }
}

std::vector<std::string> registeredTemporaries() {
    std::vector<std::string> paths;
    for (const Slot &slot : slots)
        if (slot.state.load() == kLive) paths.emplace_back(slot.path);
    return paths;
}

}  // namespace tierflow
