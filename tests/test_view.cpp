// `tierflow view`'s server (tools/view/view_server.h) in-process on a free port of 127.0.0.1,
// driven by httplib's client, on the selected device (PoCL under ctest), at 64x64 or less.
//
//   case                                          expected
//   no token, a wrong token, a path not its own    403, 403, 404; the right token in query or header 200
//   malformed JSON, 1e999, an unknown key, a NaN   400 with one line naming the fault; a body over
//   or null camera, a camera on its target, a      the limit 413 (httplib's answer); then a good
//   huge image, a wrong format, a body too large   request still gets a JPEG of the asked size
//   a saved view (volume, local and global; mesh)  parseScene + a fresh SceneRenderer of the saved
//                                                  JSON give the PNG bytes of the server's still
//   a view request                                 the overrides and the saved JSON say the same
//   --budget: an interactive frame, then refine   the level named; refinement ends on the
//                                                  unbudgeted still's PNG bytes

#include <doctest/doctest.h>
#include <httplib.h>
#include <nlohmann/json.hpp>
#include <turbojpeg.h>

#include <fstream>
#include <string>
#include <thread>

#include <unistd.h>

#include "host/io/image_io.h"
#include "host/scene/scene_renderer.h"
#include "tests/support.h"
#include "tools/view/view_server.h"
#include "tools/view/view_state.h"

using namespace tierflow;
using nlohmann::json;

namespace {

/// A scene file in the scratch folder, its transfer function given by absolute path; the name
/// carries the process id, since ctest runs the cases as parallel processes.
std::filesystem::path writeScene(const std::string &name, json scene) {
    const std::filesystem::path file = scratchFile("tierflow-view-test", std::to_string(::getpid()) + "-" + name);
    std::ofstream(file) << scene.dump(2);
    return file;
}

std::filesystem::path transferFunction(const std::string &name) {
    return dataFolder() / "transfer-functions" / (name + ".json");
}

std::filesystem::path volumeScene() {
    return writeScene("volume.json", {
        {"volume", {{"procedural", "marschner-lobb"}, {"size", 24}}},
        {"transfer_function", transferFunction("marschner-lobb").string()},
        {"camera", {{"eye", {2.5, 1.5, 2.0}}, {"target", {0.0, 0.0, 0.0}}, {"up", {0, 0, 1}}, {"fov_y", 35}}},
        {"image", {{"width", 48}, {"height", 40}}},
        {"background", {0.1, 0.1, 0.1, 1.0}},
        {"lights", {{{"direction", {-0.5, 0.6, -0.6}}}}},
        {"step", 0.5},
    });
}

std::filesystem::path meshScene() {
    return writeScene("mesh.json", {
        {"mesh", {{"procedural", "graded"}, {"cells", 4}, {"volume_ratio", 50}}},
        {"transfer_function", transferFunction("pbvr-heat").string()},
        {"camera", {{"eye", {2.5, 1.8, 2.2}}, {"target", {0.0, 0.0, 0.0}}, {"up", {0, 0, 1}}, {"fov_y", 40}}},
        {"image", {{"width", 32}, {"height", 24}}},
        {"pbvr", {{"p_max", 20000}, {"repetitions", 2}, {"subpixel_level", 2}, {"seed", 7}}},
    });
}

/// The server on a thread for the life of the fixture, and a client of it.
struct RunningServer {
    view::ViewServer server;
    std::thread thread;
    httplib::Client client;
    httplib::Headers withToken;

    explicit RunningServer(const std::filesystem::path &scene, double budgetMilliseconds = 0.0)
        : server(testExecutor(), options(scene, budgetMilliseconds)), thread([this] { server.serve(); }),
          client("127.0.0.1", server.port()), withToken{{"X-Tierflow-Token", server.token()}} {
        // The socket is bound before the thread listens, so this first request waits in the
        // backlog rather than failing; once it is answered, stop() is sure to end serve().
        client.set_read_timeout(300, 0);
        const httplib::Result page = client.Get("/", withToken);
        REQUIRE(page);
        REQUIRE(page->status == 200);
    }
    ~RunningServer() {
        server.stop();
        thread.join();
    }
    static view::ViewServerOptions options(const std::filesystem::path &scene, double budgetMilliseconds) {
        view::ViewServerOptions result;
        result.scene = scene;
        result.budgetMilliseconds = budgetMilliseconds;
        result.transferFunctionFolder = dataFolder() / "transfer-functions";
        return result;
    }
    httplib::Result post(const std::string &path, const std::string &body) {
        return client.Post(path.c_str(), withToken, body, "application/json");
    }
};

/// The size in a JPEG's header.
std::pair<int, int> jpegSize(const std::string &bytes) {
    tjhandle decoder = tjInitDecompress();
    int width = 0, height = 0, subsampling = 0, colorspace = 0;
    const int failed = tjDecompressHeader3(decoder, reinterpret_cast<const unsigned char *>(bytes.data()),
                                           (unsigned long)bytes.size(), &width, &height, &subsampling, &colorspace);
    tjDestroy(decoder);
    return failed ? std::pair{-1, -1} : std::pair{width, height};
}

/// The PNG bytes a fresh renderer makes of the saved scene, parsed from a file beside nothing
/// else (its paths must be absolute), as `tierflow render saved.json -o view.png` would.
std::string renderSaved(const std::string &saved) {
    const Scene scene = parseScene(saved, scratchFile("tierflow-view-test-elsewhere", "saved.json"));
    SceneRenderer renderer(testExecutor(), scene);
    const std::vector<uint8_t> png = encodePngBytes(renderer.render(scene, PixelEncoding::Rgba8).image);
    return std::string(png.begin(), png.end());
}

/// The fraction of a PNG's pixels whose colour differs from the first pixel's (a frame that
/// shows something).
double fractionUnlikeTheCorner(const std::string &png) {
    const std::filesystem::path file = scratchFile("tierflow-view-test", std::to_string(::getpid()) + "-still.png");
    std::ofstream(file, std::ios::binary) << png;
    const RgbaImage image = readPng(file);
    size_t unlike = 0;
    for (const glm::vec4 &pixel : image.pixels) unlike += pixel != image.pixels.front();
    return double(unlike) / double(image.pixels.size());
}

void checkSavedViewReproducesStill(RunningServer &running, const json &request) {
    const httplib::Result still = running.post("/api/frame?format=png", request.dump());
    REQUIRE(still);
    REQUIRE_MESSAGE(still->status == 200, still->body);
    CHECK(still->get_header_value("Content-Type") == "image/png");
    const httplib::Result saved = running.post("/api/save", request.dump());
    REQUIRE(saved);
    REQUIRE_MESSAGE(saved->status == 200, saved->body);
    CHECK(saved->get_header_value("Content-Disposition").find("view.json") != std::string::npos);
    const std::string rendered = renderSaved(saved->body);
    CHECK(fractionUnlikeTheCorner(still->body) > 0.05);
    CHECK_MESSAGE(rendered == still->body, "the saved view renders other pixels than the server's still");
}

}  // namespace

TEST_CASE("view: every request needs the token, and only the server's own routes exist" * doctest::timeout(300)) {
    RunningServer running(volumeScene());
    const std::string token = running.server.token();
    CHECK(token.size() == 32);
    CHECK(token.find_first_not_of("0123456789abcdef") == std::string::npos);
    CHECK(token != view::randomToken());
    CHECK(running.server.url() == "http://127.0.0.1:" + std::to_string(running.server.port()) + "/?token=" + token);

    httplib::Client bare("127.0.0.1", running.server.port());
    for (const std::string &path : {std::string("/"), std::string("/api/info"), std::string("/?token=0123"),
                                    "/?token=" + std::string(token.size(), '0')}) {
        const httplib::Result result = bare.Get(path.c_str());
        REQUIRE(result);
        CHECK_MESSAGE(result->status == 403, path);
    }
    const httplib::Result wrongHeader = bare.Post("/api/frame", {{"X-Tierflow-Token", token + "0"}}, "{}", "application/json");
    REQUIRE(wrongHeader);
    CHECK(wrongHeader->status == 403);
    const httplib::Result noToken = bare.Post("/api/frame", "{}", "application/json");
    REQUIRE(noToken);
    CHECK(noToken->status == 403);

    const httplib::Result page = bare.Get(("/?token=" + token).c_str());
    REQUIRE(page);
    CHECK(page->status == 200);
    CHECK(page->body.find("<canvas") != std::string::npos);
    const httplib::Result info = running.client.Get("/api/info", running.withToken);
    REQUIRE(info);
    REQUIRE(info->status == 200);
    const json described = json::parse(info->body);
    CHECK(described["image"]["width"] == 48);
    CHECK(described["mesh"] == false);
    CHECK(described["transfer_functions"][0] == view::kSceneTransferFunction);
    CHECK(described["transfer_functions"].size() > 2);
    // Never a file from disk, whatever the path.
    for (const char *path : {"/page.html", "/../CMakeLists.txt", "/data/scenes/default.json", "/api/frame"}) {
        const httplib::Result result = running.client.Get(path, running.withToken);
        REQUIRE(result);
        CHECK_MESSAGE(result->status == 404, path);
    }
}

TEST_CASE("view: malformed requests get 400 with a message, and the server keeps serving" * doctest::timeout(300)) {
    RunningServer running(volumeScene());
    const struct {
        std::string body;
        std::string message;
    } bad[] = {
        {"{\"camera\": ", "malformed JSON"},
        {"[1, 2]", "must be a JSON object"},
        {"{\"zoom\": 2}", "unknown key 'zoom'"},
        {"{\"camera\": {\"eyes\": [0, 0, 3]}}", "unknown key 'camera.eyes'"},
        {"{\"camera\": {\"eye\": [NaN, 0, 3]}}", "malformed JSON"},
        {"{\"camera\": {\"eye\": [1e999, 0, 3]}}", "malformed JSON"},
        {"{\"camera\": {\"eye\": [null, 0, 3]}}", "'camera.eye' must be an array of 3 finite numbers"},
        {"{\"camera\": {\"eye\": [0, 0, 0]}}", "camera.eye equals camera.target"},
        {"{\"camera\": {\"fov_y\": 180}}", "camera.fov_y"},
        {"{\"image\": {\"width\": 100000, \"height\": 64}}", "'image.width' must be an integer in [1, 2048]"},
        {"{\"image\": {\"width\": 64.5}}", "'image.width' must be an integer"},
        {"{\"illumination\": \"radiosity\"}", "'illumination' must be \"local\" or \"global\""},
        {"{\"transfer_function\": \"../../etc/passwd\"}", "'transfer_function' must be one of the listed names"},
        {"{\"opacity_scale\": 0}", "'opacity_scale' must be in [0.001, 1000]"},
        {"{\"pbvr_particles\": 1000}", "applies to mesh scenes"},
        {"{\"interacting\": 1}", "'interacting' must be true or false"},
    };
    for (const auto &[body, message] : bad) {
        const httplib::Result result = running.post("/api/frame", body);
        REQUIRE(result);
        CHECK_MESSAGE(result->status == 400, body);
        CHECK_MESSAGE(result->body.find(message) != std::string::npos, body << " -> " << result->body);
        CHECK_MESSAGE(result->body.find('\n') == result->body.size() - 1, "one line: " << result->body);
    }
    const httplib::Result format = running.post("/api/frame?format=gif", "{}");
    REQUIRE(format);
    CHECK(format->status == 400);
    const httplib::Result saveBad = running.post("/api/save", "{\"camera\": {\"up\": [0, 0, 0]}}");
    REQUIRE(saveBad);
    CHECK(saveBad->status == 400);
    // A body over the limit (16 KiB) is refused before it is read: httplib answers 413.
    const httplib::Result large = running.post("/api/frame", "{\"interacting\": true" + std::string(20000, ' ') + "}");
    REQUIRE(large);
    CHECK(large->status == 413);

    const httplib::Result good =
        running.post("/api/frame", R"({"image": {"width": 64, "height": 56}, "camera": {"eye": [0, 3, 1]}, "interacting": true})");
    REQUIRE(good);
    REQUIRE_MESSAGE(good->status == 200, good->body);
    CHECK(good->get_header_value("Content-Type") == "image/jpeg");
    CHECK(jpegSize(good->body) == std::pair{64, 56});
    CHECK(std::stod(good->get_header_value("X-Frame-Ms")) > 0.0);
    CHECK(std::stod(good->get_header_value("X-Encode-Ms")) >= 0.0);
    CHECK(good->get_header_value("X-Knobs").find("64x56, step 0.5, illumination local") == 0);
}

TEST_CASE("view: a saved view renders to the server's still, bit for bit" * doctest::timeout(600)) {
    RunningServer running(volumeScene());
    SUBCASE("the scene's own view") { checkSavedViewReproducesStill(running, json::object()); }
    SUBCASE("another camera, light, transfer function and opacity") {
        checkSavedViewReproducesStill(running, {
            {"camera", {{"eye", {-1.0, 2.5, 1.5}}, {"target", {0.1, 0.0, 0.0}}, {"up", {0, 0, 1}}, {"fov_y", 30}}},
            {"image", {{"width", 40}, {"height", 36}}},
            {"light_direction", {0.3, -0.2, -0.9}},
            {"transfer_function", "grey-ramp"},
            {"opacity_scale", 2.5},
        });
    }
    SUBCASE("global illumination") {
        checkSavedViewReproducesStill(running, {{"illumination", "global"}, {"image", {{"width", 32}, {"height", 32}}},
                                                {"opacity_scale", 0.5}});
    }
}

TEST_CASE("view: a mesh scene's saved view renders to the server's still, bit for bit" * doctest::timeout(600)) {
    RunningServer running(meshScene());
    const httplib::Result info = running.client.Get("/api/info", running.withToken);
    REQUIRE(info);
    CHECK(json::parse(info->body)["pbvr_particles"] == 20000);
    CHECK(running.post("/api/frame", R"({"light_direction": [0, 0, -1]})")->status == 400);
    checkSavedViewReproducesStill(running, {
        {"camera", {{"eye", {-2.0, 2.0, 2.0}}}},
        {"pbvr_particles", 30000},
        {"transfer_function", "grey-ramp"},
    });
    const httplib::Result frame = running.post("/api/frame", R"({"pbvr_particles": 10000, "interacting": true})");
    REQUIRE(frame);
    REQUIRE(frame->status == 200);
    CHECK(jpegSize(frame->body) == std::pair{32, 24});
    CHECK(frame->get_header_value("X-Knobs").find("32x24, p_max 1e+04, repetitions 2") == 0);
}

// With --budget, an interactive frame comes from the budget's levels and names its level; the
// still then refines frame by frame (X-Refined: more) and ends with the scene's own image, the
// bytes of a server without a budget; a view change restarts the refinement.
TEST_CASE("view: with a budget, interactive frames name their level and the still refines to the scene's image" *
          doctest::timeout(600)) {
    const std::filesystem::path scene = volumeScene();
    const json view = {{"camera", {{"eye", {-1.0, 2.5, 1.5}}, {"target", {0.1, 0.0, 0.0}}, {"up", {0, 0, 1}}}},
                       {"image", {{"width", 64}, {"height", 64}}}};
    std::string unbudgeted;
    {
        RunningServer plain(scene);
        const httplib::Result still = plain.post("/api/frame?format=png", view.dump());
        REQUIRE(still);
        REQUIRE(still->status == 200);
        unbudgeted = still->body;
        CHECK(still->get_header_value("X-Refined") == "done");
    }
    // 1 ms: only the fastest level fits, so the refinement walks the whole curve.
    RunningServer running(scene, 1.0);
    json interactive = view;
    interactive["interacting"] = true;
    const httplib::Result first = running.post("/api/frame", interactive.dump());
    REQUIRE(first);
    REQUIRE_MESSAGE(first->status == 200, first->body);
    CHECK(jpegSize(first->body) == std::pair{64, 64});
    // The fastest level measured (which one depends on the machine's load while measuring).
    CHECK(first->get_header_value("X-Knobs").find("level: ") != std::string::npos);
    CHECK(first->get_header_value("X-Knobs").find("level: the scene's own") == std::string::npos);
    CHECK(first->get_header_value("X-Refined") == "more");
    CHECK(running.post("/api/frame?refine=2", view.dump())->status == 400);
    std::string last;
    int frames = 0;
    for (std::string refined = "more"; refined == "more"; ++frames) {
        REQUIRE(frames < 16);
        const httplib::Result frame = running.post("/api/frame?format=png&refine=1", view.dump());
        REQUIRE(frame);
        REQUIRE_MESSAGE(frame->status == 200, frame->body);
        refined = frame->get_header_value("X-Refined");
        last = frame->body;
    }
    CHECK(frames >= 2);
    CHECK_MESSAGE(last == unbudgeted, "the refined still differs from the unbudgeted one");
    // Refining another view starts it with a budgeted frame.
    json other = view;
    other["opacity_scale"] = 2.0;
    const httplib::Result restarted = running.post("/api/frame?format=png&refine=1", other.dump());
    REQUIRE(restarted);
    CHECK(restarted->get_header_value("X-Refined") == "more");
    CHECK(restarted->get_header_value("X-Knobs").find("level: the scene's own") == std::string::npos);
}

TEST_CASE("view: a request's overrides and its saved scene say the same") {
    const view::ViewContext context = view::makeViewContext(volumeScene(), dataFolder() / "transfer-functions");
    const view::ViewState state = view::parseViewState(
        R"({"camera": {"eye": [1, 2, 3]}, "transfer_function": "grey-ramp", "opacity_scale": 4, "illumination": "global"})",
        context);
    const std::vector<std::string> expected = {
        "camera.eye=[1,2,3]",
        "illumination=\"global\"",
        "transfer_function=" + json(transferFunction("grey-ramp").string()).dump(),
        // grey-ramp.json's own unit distance over the scale
        "opacity_unit_distance=" + json(readTransferFunction(transferFunction("grey-ramp")).unitDistance / 4).dump(),
    };
    CHECK(state.overrides() == expected);
    const json saved = view::savedScene(state, context);
    CHECK(saved["camera"]["eye"] == json({1, 2, 3}));
    CHECK(saved["camera"]["fov_y"] == 35);
    CHECK(saved["illumination"] == "global");
    CHECK(saved["opacity_unit_distance"] == readTransferFunction(transferFunction("grey-ramp")).unitDistance / 4);
    const Scene fromOverrides = view::sceneOfView(state, context);
    const Scene fromSaved = parseScene(saved.dump(), "/nowhere/saved.json");
    CHECK(fromSaved.transferFunctionFile == fromOverrides.transferFunctionFile);
    CHECK(*fromSaved.opacityUnitDistance == *fromOverrides.opacityUnitDistance);
    CHECK(fromSaved.raycast.camera.eye == fromOverrides.raycast.camera.eye);
    CHECK(fromSaved.globalIllumination);
}
