#include "host/io/vtk_messages.h"

#include <vtkAlgorithm.h>
#include <vtkCommand.h>
#include <vtkExecutive.h>
#include <vtkLogger.h>
#include <vtkObjectFactory.h>
#include <vtkOutputWindow.h>
#include <vtkXMLReader.h>

#include <cctype>
#include <mutex>
#include <string_view>

namespace tierflow {

namespace {

std::string_view trim(std::string_view text) {
    const auto isSpace = [](char c) { return std::isspace(static_cast<unsigned char>(c)) != 0; };
    while (!text.empty() && isSpace(text.front())) text.remove_prefix(1);
    while (!text.empty() && isSpace(text.back())) text.remove_suffix(1);
    return text;
}

/// "ERROR: In f.cxx, line 5\nvtkNrrdReader (0x55d0): Unknown endian\n\n" -> "vtkNrrdReader: Unknown endian".
std::string condense(std::string text) {
    if (text.rfind("ERROR: In ", 0) == 0 || text.rfind("Warning: In ", 0) == 0 ||
        text.rfind("Generic Warning: In ", 0) == 0) {
        const size_t lineEnd = text.find('\n');
        text = lineEnd == std::string::npos ? "" : text.substr(lineEnd + 1);
    }
    text = std::string(trim(text.substr(0, text.find('\n'))));
    const size_t pointer = text.find(" (0x");
    const size_t pointerEnd = text.find("): ", pointer == std::string::npos ? 0 : pointer);
    if (pointer != std::string::npos && pointerEnd != std::string::npos)
        text = text.substr(0, pointer) + text.substr(pointerEnd + 1);
    // VTK quotes header text, which may be any bytes: keep the message one printable line.
    for (char &c : text)
        if (!std::isprint(static_cast<unsigned char>(c))) c = '?';
    return text.size() > 200 ? text.substr(0, 200) + "..." : text;
}

}  // namespace

/// The global output window while a VtkMessages lives: what VTK would print goes to its owner.
class CapturingOutputWindow : public vtkOutputWindow {
  public:
    static CapturingOutputWindow *New();
    vtkTypeMacro(CapturingOutputWindow, vtkOutputWindow);
    VtkMessages *owner = nullptr;
    void DisplayText(const char *text) override {
        if (owner == nullptr || text == nullptr) return;
        owner->record(GetCurrentMessageType() == MESSAGE_TYPE_ERROR, text);
    }
};
vtkStandardNewMacro(CapturingOutputWindow);

VtkMessages::VtkMessages(Warnings warnings) : warningPolicy_(warnings) {
    command_->SetCallback(&VtkMessages::onMessage);
    command_->SetClientData(this);
    previousWindow_ = vtkOutputWindow::GetInstance();
    previousWindow_->Register(nullptr);  // SetInstance drops the global reference
    CapturingOutputWindow *window = CapturingOutputWindow::New();
    window->owner = this;
    window_ = window;
    vtkOutputWindow::SetInstance(window);
    // VTK's macros also hand each message to vtkLogger, which prints it on stderr before any
    // output window sees it. tierflow logs nothing through it, and vtkLogger has no getter to
    // restore a level from, so its stderr output is off for the process, once.
    static std::once_flag silenced;
    std::call_once(silenced, [] { vtkLogger::SetStderrVerbosity(vtkLogger::VERBOSITY_OFF); });
}

VtkMessages::~VtkMessages() {
    command_->SetClientData(nullptr);
    static_cast<CapturingOutputWindow *>(window_)->owner = nullptr;
    vtkOutputWindow::SetInstance(previousWindow_);
    previousWindow_->UnRegister(nullptr);
    window_->Delete();
}

void VtkMessages::watch(vtkAlgorithm *algorithm) {
    for (vtkObject *source : {static_cast<vtkObject *>(algorithm), static_cast<vtkObject *>(algorithm->GetExecutive())}) {
        source->AddObserver(vtkCommand::ErrorEvent, command_);
        source->AddObserver(vtkCommand::WarningEvent, command_);
    }
}

void VtkMessages::watchXml(vtkXMLReader *reader) {
    watch(reader);
    reader->SetReaderErrorObserver(command_);
    reader->SetParserErrorObserver(command_);
}

std::string VtkMessages::first() const {
    if (!errors_.empty()) return errors_.front();
    if (!warnings_.empty()) return warnings_.front();
    return "no message";
}

void VtkMessages::onMessage(vtkObject *, unsigned long event, void *clientData, void *callData) {
    auto *self = static_cast<VtkMessages *>(clientData);
    if (self == nullptr) return;
    self->record(event == vtkCommand::ErrorEvent, callData ? static_cast<const char *>(callData) : "");
}

void VtkMessages::record(bool isError, const std::string &raw) {
    if (!isError && warningPolicy_ == Warnings::PromoteErrorText) {
        if (raw.find("rror") == std::string::npos) return;
        isError = true;
    }
    (isError ? errors_ : warnings_).push_back(condense(raw));
}

StreamCapture::StreamCapture(std::ostream &stream) : stream_(stream), previous_(stream.rdbuf(captured_.rdbuf())) {}

StreamCapture::~StreamCapture() { stream_.rdbuf(previous_); }

std::string StreamCapture::firstLine() const {
    std::istringstream lines(captured_.str());
    for (std::string line; std::getline(lines, line);) {
        const size_t begin = line.find_first_not_of(" \t\r");
        if (begin == std::string::npos) continue;
        line = line.substr(begin, 200);
        for (char &c : line)
            if (!std::isprint(static_cast<unsigned char>(c))) c = '?';
        return line;
    }
    return "";
}

}  // namespace tierflow
