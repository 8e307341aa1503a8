#pragma once
// The one way tierflow writes a file: into a temporary beside it, renamed into place once
// complete, so a reader never sees a half-written output. Every temporary is registered while it
// exists, so that SIGINT or SIGTERM (once removeTemporariesOnSignals() ran) unlinks it instead of
// leaving "<name>.tmp-PID<ext>" behind; an OutputBatch makes several outputs appear together or
// not at all (a render's image, statistics and trace).

#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace tierflow {

/// A registered temporary beside `target`: "<stem>.tmp-<pid><extension>", so that writers which
/// pick the format by the extension (VTK's mesh writers) write the target's format. Removed by
/// the destructor unless commit() renamed it over the target.
class TemporaryFile {
  public:
    explicit TemporaryFile(std::filesystem::path target);
    ~TemporaryFile();
    TemporaryFile(const TemporaryFile &) = delete;
    TemporaryFile &operator=(const TemporaryFile &) = delete;

    const std::filesystem::path &path() const { return path_; }
    const std::filesystem::path &target() const { return target_; }
    /// Renames the temporary over the target; on failure removes it and returns the reason.
    std::string commit();
    void discard();

  private:
    std::filesystem::path target_, path_;
    int slot_ = -1;  ///< its place in the signal handler's registry; -1: not registered
    bool live_ = true;
};

/// Outputs written now and renamed into place together by commit(), in the order they were
/// added; if any write or rename fails, none of them is left (those already renamed are removed:
/// a failed run leaves no output).
class OutputBatch {
  public:
    OutputBatch() = default;
    ~OutputBatch() = default;  // uncommitted temporaries go with their TemporaryFile
    OutputBatch(const OutputBatch &) = delete;
    OutputBatch &operator=(const OutputBatch &) = delete;
    void add(std::unique_ptr<TemporaryFile> written, std::string failure);
    /// InputError "file: <failure>: <why>" for the first rename that fails.
    void commit();

  private:
    std::vector<std::pair<std::unique_ptr<TemporaryFile>, std::string>> files_;
};

/// Runs `writeTo(temporary)` and renames the result over `file` (or, with a batch, leaves that to
/// batch->commit()). Failures are an InputError "file: <failure>: <why>", e.g. failure = "cannot
/// write PNG image" (empty: "file: <why>", for writers whose message says what failed); the
/// temporary is removed.
void writeAtomically(const std::filesystem::path &file, const std::string &failure,
                     const std::function<void(const std::filesystem::path &)> &writeTo,
                     OutputBatch *batch = nullptr);

/// Text through writeAtomically; failures read "file: cannot write <what> file: <why>", e.g. what =
/// "statistics".
void writeTextAtomically(const std::filesystem::path &file, const std::string &text, const std::string &what,
                         OutputBatch *batch = nullptr);

/// Exception text in one line, for messages quoting a library's error.
std::string oneLine(std::string text);

/// Installs a SIGINT and SIGTERM handler that unlinks every registered temporary and then dies of
/// the signal as it would have (default action re-raised). A signal whose disposition is not the
/// default (ignored under nohup, or the program's own handler) is left alone.
void removeTemporariesOnSignals();

/// The temporaries registered now (tests).
std::vector<std::string> registeredTemporaries();

}  // namespace tierflow
