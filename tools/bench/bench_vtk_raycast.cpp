// tierflow's local ray caster against VTK's CPU ray caster (vtkFixedPointVolumeRayCastMapper)
// on the same volume, transfer function, camera, light, step and image size: the default scene
// (the 128 x 128 x 84 MRI head), 512 x 512, step 0.5, shaded. Prints the times of tierflow with
// the scene's settings and with one of issue 17's knobs changed (gradients, ray packets, opacity
// correction, jitter, skipping) and of VTK, each image's RMSE against the
// double-precision reference at a fine step and against the other renderer; writes DIR/vtk.json,
// DIR/vtk.comparison.csv and both images (tierflow's with the scene's settings) as PNG.
//
//   tierflow_bench_vtk_raycast [--device D] [--data DIR] [--scene FILE] [--out DIR] [--quick] [--size N]
//                              [--repeats R]
//
// VTK's render window needs an X display (Debian's VTK 9.1 has neither OSMesa nor EGL); `tierflow
// bench` runs this under xvfb-run where there is none. The images differ in details, by design
// of the two renderers (see the note written with the table).

#include <vtkCamera.h>
#include <vtkColorTransferFunction.h>
#include <vtkFixedPointVolumeRayCastMapper.h>
#include <vtkFloatArray.h>
#include <vtkImageData.h>
#include <vtkLight.h>
#include <vtkNew.h>
#include <vtkPiecewiseFunction.h>
#include <vtkPointData.h>
#include <vtkRenderWindow.h>
#include <vtkRenderer.h>
#include <vtkUnsignedCharArray.h>
#include <vtkVolume.h>
#include <vtkVolumeProperty.h>
#include <vtkWindowToImageFilter.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <string>

#include "dispatcher/executor.h"
#include "host/io/image_io.h"
#include "host/raycast/raycaster.h"
#include "host/scene/device_tuning.h"
#include "host/scene/renderer_choice.h"
#include "host/scene/scene.h"
#include "tools/bench/bench_raycast.h"
#include "tools/bench/bench_report.h"
#include "tools/cli/cli_common.h"

using namespace tierflow;
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

struct Options {
    std::string device;
    fs::path data, scene, out = "out/bench";
    bool quick = false;
    int size = 512;
    unsigned repeats = 7;
};

[[noreturn]] void usage(const std::string &message) {
    std::fprintf(stderr, "tierflow_bench_vtk_raycast: error: %s\n", message.c_str());
    std::exit(2);
}

Options parse(int argc, char **argv) {
    Options options;
    bool sizeGiven = false, repeatsGiven = false;
    for (int i = 1; i < argc; ++i) {
        std::string arg = argv[i];
        auto next = [&]() -> std::string {
            if (i + 1 >= argc) usage(arg + " needs a value");
            return argv[++i];
        };
        auto positive = [&](int maximum) {
            std::string text = next();
            char *end = nullptr;
            long value = std::strtol(text.c_str(), &end, 10);
            if (text.empty() || *end || value < 1 || value > maximum) usage(arg + ": expected 1.." + std::to_string(maximum));
            return int(value);
        };
        if (arg == "--device") options.device = next();
        else if (arg == "--data") options.data = next();
        else if (arg == "--out") options.out = next();
        else if (arg == "--scene") options.scene = next();
        else if (arg == "--quick") options.quick = true;
        else if (arg == "--size") options.size = positive(4096), sizeGiven = true;
        else if (arg == "--repeats") options.repeats = unsigned(positive(1000)), repeatsGiven = true;
        else usage("unknown option " + arg);
    }
    if (options.quick && !sizeGiven) options.size = 128;
    if (options.quick && !repeatsGiven) options.repeats = 2;
    options.data = cli::resolveDataFolder(options.data);
    if (options.scene.empty()) options.scene = options.data / "scenes" / "default.json";
    return options;
}

vtkNew<vtkImageData> toVtk(const Volume &volume) {
    vtkNew<vtkImageData> image;
    image->SetDimensions(volume.dims[0], volume.dims[1], volume.dims[2]);
    image->SetSpacing(volume.spacing.x, volume.spacing.y, volume.spacing.z);
    image->SetOrigin(volume.origin.x, volume.origin.y, volume.origin.z);
    vtkNew<vtkFloatArray> scalars;
    scalars->SetNumberOfComponents(1);
    scalars->SetNumberOfTuples(vtkIdType(volume.voxelCount()));
    std::copy(volume.values.begin(), volume.values.end(), scalars->GetPointer(0));
    scalars->SetName("scalars");
    image->GetPointData()->SetScalars(scalars);
    return image;
}

/// The window's RGB, row 0 at the top like tierflow's images, alpha 1.
RgbaImage readWindow(vtkRenderWindow *window, int size) {
    vtkNew<vtkWindowToImageFilter> grab;
    grab->SetInput(window);
    grab->SetInputBufferTypeToRGB();
    grab->ReadFrontBufferOff();
    grab->Update();
    vtkImageData *pixels = grab->GetOutput();
    auto *bytes = static_cast<unsigned char *>(pixels->GetScalarPointer());
    int dims[3];
    pixels->GetDimensions(dims);
    if (dims[0] != size || dims[1] != size) throw std::runtime_error("VTK window has the wrong size");
    RgbaImage image(size, size);
    for (int y = 0; y < size; ++y)
        for (int x = 0; x < size; ++x) {
            const unsigned char *p = bytes + 3 * (size_t(size - 1 - y) * size + x);
            image.at(x, y) = glm::vec4(p[0] / 255.0f, p[1] / 255.0f, p[2] / 255.0f, 1.0f);
        }
    return image;
}

/// RGB composited over the scene's background, clamped, alpha 1: what a window shows.
RgbaImage flatten(const RgbaImage &premultiplied, const glm::dvec4 &background) {
    RgbaImage image(premultiplied.width, premultiplied.height);
    for (size_t i = 0; i < image.pixels.size(); ++i) {
        const glm::vec4 p = premultiplied.pixels[i];
        glm::vec3 rgb = glm::vec3(p) + (1.0f - p.a) * glm::vec3(background) * float(background.a);
        image.pixels[i] = glm::vec4(glm::clamp(rgb, 0.0f, 1.0f), 1.0f);
    }
    return image;
}

}  // namespace

int main(int argc, char **argv) {
    const Options options = parse(argc, argv);
    try {
        Scene scene = loadScene(options.scene);
        Volume volume = loadSceneVolume(scene);
        TransferFunction transferFunction = loadSceneTransferFunction(scene);
        const Device device = selectDevices(options.device).front();
        const bench::Metadata metadata = bench::collectMetadata(device, options.quick);

        // tierflow, tiles layout, on the selected device (PoCL in the comparison the issue asks for).
        Executor executor({device});
        Raycaster raycaster(executor, volume, transferFunction);
        RaycastSettings settings = chooseRenderer(scene, tuningFor(device)).raycast;
        settings.width = settings.height = options.size;
        // Issue 17's variants: the scene's settings (skipping and jitter on by default) first.
        // Each variant changes the scene's settings in one way (issue 17's knobs).
        struct Variant {
            std::string name;
            std::function<void(RaycastSettings &)> change;
            bench::RepeatedTiming timing;
            RgbaImage shown;
        };
        const std::string packets = "packets of " + std::to_string(settings.packetWidth);
        std::vector<Variant> variants = {
            {"scene settings (skipping, jitter, " + packets + ", opacity table)", [](RaycastSettings &) {}, {}, {}},
            {"cached gradients", [](RaycastSettings &s) { s.gradients = GradientMode::Cached; }, {}, {}},
            {"per-sample gradients", [](RaycastSettings &s) { s.gradients = GradientMode::PerSample; }, {}, {}},
            {"one ray per work-item", [](RaycastSettings &s) { s.packetWidth = 1; }, {}, {}},
            {"opacity corrected per sample", [](RaycastSettings &s) { s.opacityCorrection = OpacityCorrection::PerSample; }, {}, {}},
            {"no jitter", [](RaycastSettings &s) { s.jitter = false; }, {}, {}},
            {"no skipping", [](RaycastSettings &s) { s.emptySpaceSkipping = false; }, {}, {}},
            {"one ray per work-item, opacity per sample, no skipping",
             [](RaycastSettings &s) {
                 s.packetWidth = 1;
                 s.opacityCorrection = OpacityCorrection::PerSample;
                 s.emptySpaceSkipping = false;
             },
             {},
             {}}};
        for (Variant &variant : variants) {
            RaycastSettings variantSettings = settings;
            variant.change(variantSettings);
            RgbaImage frame;
            variant.timing = bench::timeRepeated(options.repeats, [&] {
                RunReport report;
                frame = raycaster.render(variantSettings, &report);
                return report;
            });
            variant.shown = flatten(frame, scene.raycast.background);
        }
        const RgbaImage &tierflowShown = variants.front().shown;

        // VTK, the same inputs.
        vtkNew<vtkImageData> image = toVtk(volume);
        vtkNew<vtkColorTransferFunction> color;
        for (const auto &point : transferFunction.color) color->AddRGBPoint(point.x, point.rgb.r, point.rgb.g, point.rgb.b);
        vtkNew<vtkPiecewiseFunction> opacity;
        for (const auto &point : transferFunction.opacity) opacity->AddPoint(point.x, point.alpha);
        vtkNew<vtkVolumeProperty> property;
        property->SetColor(color);
        property->SetScalarOpacity(opacity);
        property->SetScalarOpacityUnitDistance(transferFunction.unitDistance);
        property->SetInterpolationTypeToLinear();
        property->SetShade(scene.raycast.shading.enabled ? 1 : 0);
        property->SetAmbient(scene.raycast.shading.ambient);
        property->SetDiffuse(scene.raycast.shading.diffuse);
        property->SetSpecular(scene.raycast.shading.specular);
        property->SetSpecularPower(scene.raycast.shading.shininess);

        vtkNew<vtkFixedPointVolumeRayCastMapper> mapper;
        mapper->SetInputData(image);
        const double smallestSpacing = std::min({volume.spacing.x, volume.spacing.y, volume.spacing.z});
        mapper->SetAutoAdjustSampleDistances(0);
        mapper->SetLockSampleDistanceToInputSpacing(0);
        mapper->SetSampleDistance(scene.raycast.stepVoxels * smallestSpacing);
        mapper->SetImageSampleDistance(1.0);
        vtkNew<vtkVolume> actor;
        actor->SetMapper(mapper);
        actor->SetProperty(property);

        vtkNew<vtkRenderer> renderer;
        renderer->AddVolume(actor);
        renderer->SetBackground(scene.raycast.background.r, scene.raycast.background.g, scene.raycast.background.b);
        renderer->AutomaticLightCreationOff();
        const std::vector<DirectionalLight> lights =
            scene.raycast.lights.empty()
                ? std::vector<DirectionalLight>{DirectionalLight{
                      glm::normalize(scene.raycast.camera.target - scene.raycast.camera.eye)}}
                : scene.raycast.lights;
        for (const DirectionalLight &light : lights) {
            vtkNew<vtkLight> vtkLightSource;
            vtkLightSource->SetLightTypeToSceneLight();
            vtkLightSource->SetPositional(false);
            vtkLightSource->SetFocalPoint(0.0, 0.0, 0.0);
            vtkLightSource->SetPosition(-light.direction.x, -light.direction.y, -light.direction.z);
            vtkLightSource->SetColor(light.color.r, light.color.g, light.color.b);
            vtkLightSource->SetIntensity(light.intensity);
            renderer->AddLight(vtkLightSource);
        }
        vtkCamera *camera = renderer->GetActiveCamera();
        camera->SetPosition(scene.raycast.camera.eye.x, scene.raycast.camera.eye.y, scene.raycast.camera.eye.z);
        camera->SetFocalPoint(scene.raycast.camera.target.x, scene.raycast.camera.target.y, scene.raycast.camera.target.z);
        camera->SetViewUp(scene.raycast.camera.up.x, scene.raycast.camera.up.y, scene.raycast.camera.up.z);
        camera->SetViewAngle(scene.raycast.camera.fovYDegrees);
        renderer->ResetCameraClippingRange();

        vtkNew<vtkRenderWindow> window;
        window->SetOffScreenRendering(1);
        window->SetSize(options.size, options.size);
        window->AddRenderer(renderer);
        window->Render();  // warm-up: window, textures, the mapper's scalar and gradient tables
        std::vector<double> wall, castSeconds;
        for (unsigned r = 0; r < options.repeats; ++r) {
            actor->Modified();
            Clock::time_point start = Clock::now();
            window->Render();
            wall.push_back(std::chrono::duration<double>(Clock::now() - start).count());
            castSeconds.push_back(mapper->GetTimeToDraw());
        }
        const RgbaImage vtkImage = readWindow(window, options.size);

        // The double-precision reference at 1/16 of the voxel (1/8 with --quick), without jitter,
        // after the timings so that its host threads do not disturb them.
        RaycastSettings referenceSettings = settings;
        referenceSettings.stepVoxels = options.quick ? 0.125 : 0.0625;
        referenceSettings.jitter = false;
        const RgbaImage reference =
            flatten(renderReference(volume, transferFunction, referenceSettings), scene.raycast.background);

        bench::SuiteResult result;
        result.suite = "vtk";
        bench::Table table{
            "comparison",
            "Local ray casting on the CPU, " + options.scene.filename().string() + " " + std::to_string(volume.dims[0]) + "x" +
                std::to_string(volume.dims[1]) + "x" + std::to_string(volume.dims[2]) + ", " + std::to_string(options.size) +
                "^2, step " + std::to_string(scene.raycast.stepVoxels).substr(0, 4) + ", shaded",
            {"renderer", "variant", "device", "ms_per_frame", "kernel_ms", "rmse_vs_reference", "psnr_db", "rmse_vs_vtk"},
            {},
            {"median of " + std::to_string(options.repeats) + " frames after a warm-up frame",
             "rmse_vs_reference: RMSE over RGB in [0, 1] as shown over the background against renderReference "
             "(double precision, no jitter) at step " + std::string(options.quick ? "1/8" : "1/16") +
                 " of the smallest spacing, the converged integral of tierflow's model; VTK's 8-bit window "
                 "adds about 0.001 of quantisation to its value",
             "variants: the first row is the scene's settings with the device's tuned values; each other row "
             "changes one of them: gradients per sample or cached once per volume (16 bits per axis), one ray per "
             "work-item instead of ray packets (the same image within 1e-5), the step's opacity correction per "
             "sample instead of baked into the table, no ray-start jitter, no empty-space skipping (the same image)",
             "tierflow: host wall time of Raycaster::render (readback included), kernel_ms from profiling events; "
             "VTK: wall time of vtkRenderWindow::Render, kernel_ms the mapper's GetTimeToDraw (the cast itself)",
             "rmse_vs_vtk: RMSE between the two as shown. Expected differences: VTK quantises "
             "scalars to 16 bits and normals to an 8-bit direction table with shading from that table, "
             "composites in 15-bit fixed point, and starts rays at its own bounding-box entry; tierflow "
             "interpolates floats, takes the gradient per sample and shades exactly"}};
        for (const Variant &variant : variants) {
            const double variantError = bench::rmse(variant.shown, reference);
            table.row({"tierflow", variant.name, device.caps.name, variant.timing.wallSeconds * 1e3,
                       variant.timing.deviceSeconds * 1e3, variantError, bench::psnr(variantError),
                       bench::rmse(variant.shown, vtkImage)});
        }
        const double vtkError = bench::rmse(vtkImage, reference);
        table.row({"vtkFixedPointVolumeRayCastMapper", "default",
                   std::string("CPU, ") + std::to_string(mapper->GetNumberOfThreads()) + " threads",
                   bench::median(wall) * 1e3, bench::median(castSeconds) * 1e3, vtkError, bench::psnr(vtkError), 0.0});
        result.tables.push_back(table);
        std::printf("%s\n", table.toText().c_str());  // `tierflow bench` prints the suite's status line
        std::fflush(stdout);
        bench::writeSuite(options.out, metadata, result);
        writePng(tierflowShown, options.out / "vtk.tierflow.png");
        writePng(vtkImage, options.out / "vtk.vtk.png");
    } catch (const std::exception &error) {
        std::fprintf(stderr, "tierflow_bench_vtk_raycast: error: %s\n", error.what());
        return 1;
    }
    return 0;
}
