#pragma once
// Collects the error and warning text of one VTK reader or writer, so that a complaint becomes
// one InputError line instead of text on stderr and an empty (or garbage) output. VTK's readers
// report problems as events, still hand back data and often leave GetErrorCode() at NoError.

#include <vtkCallbackCommand.h>
#include <vtkNew.h>

#include <iosfwd>
#include <sstream>
#include <string>
#include <vector>

class vtkAlgorithm;
class vtkObject;
class vtkOutputWindow;
class vtkXMLReader;

namespace tierflow {

class VtkMessages {
  public:
    /// What a warning means. Usually advice, quoted only when no error came; but the legacy
    /// unstructured-grid reader reports short or malformed data as a warning ("Error reading
    /// ascii data") and returns a partial grid, so mesh reading counts such warnings as errors.
    enum class Warnings {
        Quote,             ///< kept, and first() falls back to them
        PromoteErrorText,  ///< one whose text says "error" is an error; the others are dropped
    };

    explicit VtkMessages(Warnings warnings = Warnings::Quote);
    VtkMessages(const VtkMessages &) = delete;
    VtkMessages &operator=(const VtkMessages &) = delete;
    // The reader may outlive this object and still hold the command. Restores the output window.
    ~VtkMessages();

    /// An observer on the object that raises a message replaces VTK's default of logging it to
    /// stderr, so nothing global is touched.
    void watch(vtkAlgorithm *algorithm);
    /// XML readers raise parse errors from internal objects that only take observers this way.
    void watchXml(vtkXMLReader *reader);
    bool sawError() const { return !errors_.empty(); }
    /// The first error, else the first warning, in one line without VTK's file/line/pointer noise.
    std::string first() const;

  private:
    static void onMessage(vtkObject *, unsigned long event, void *clientData, void *callData);
    void record(bool isError, const std::string &raw);
    friend class CapturingOutputWindow;

    Warnings warningPolicy_;
    // VTK code that reports without an object (vtkGenericWarningMacro in the legacy readers'
    // ASCII parsing) writes to the global output window, past any observer: while this object
    // lives, that window is one that records here, and the previous one comes back after.
    vtkOutputWindow *previousWindow_ = nullptr;
    vtkOutputWindow *window_ = nullptr;
    vtkNew<vtkCallbackCommand> command_;
    std::vector<std::string> errors_, warnings_;
};

/// Holds what a library prints on a C++ stream while it lives (MetaIO and VTK's NIfTI and NRRD
/// code write to std::cerr directly, past any observer): such text is the library's error, and
/// becomes our one-line message instead of extra lines on the user's terminal.
class StreamCapture {
  public:
    explicit StreamCapture(std::ostream &stream);
    StreamCapture(const StreamCapture &) = delete;
    StreamCapture &operator=(const StreamCapture &) = delete;
    ~StreamCapture();
    /// The first non-empty line printed so far, printable and short; empty when nothing was.
    std::string firstLine() const;

  private:
    // captured_ before previous_: previous_'s initializer swaps captured_'s buffer in, so it
    // must already be constructed (UBSan's vptr check in fuzz_nifti caught the other order).
    std::ostream &stream_;
    std::ostringstream captured_;
    std::streambuf *previous_;
};

}  // namespace tierflow
