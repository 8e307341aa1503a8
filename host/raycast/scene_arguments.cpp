#include "host/raycast/scene_arguments.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>

#include "host/core/camera.h"
#include "host/core/philox.h"
#include "host/core/input_error.h"
#include "host/raycast/raycast_setup.h"

namespace tierflow::raycast_detail {

BakedVolume::BakedVolume(const Volume &volume, const TransferFunction &transferFunction)
    : volume(volume), transferFunction(transferFunction) {
    table = bakeTable(this->volume, this->transferFunction, tableRange);
    volumeHasNaN = std::any_of(this->volume.values.begin(), this->volume.values.end(),
                               [](float value) { return std::isnan(value); });
    blocks = blockRanges(this->volume);
    occupancy = classifyBlocks(blocks, table, tableRange);
}

void BakedVolume::prepareSamples16() {
    if (samples16) return;
    samples16 = quantiseSamples(volume);
    blocks16 = blockRanges(volume.dims, *samples16);
    occupancy16 = classifyBlocks(blocks16, table, tableRange);
}

void BakedVolume::setTransferFunction(const TransferFunction &newTransferFunction) {
    transferFunction = newTransferFunction;
    table = bakeTable(volume, transferFunction, tableRange);
    occupancy = classifyBlocks(blocks, table, tableRange);
    if (samples16) occupancy16 = classifyBlocks(blocks16, table, tableRange);
    ++tableVersion;
}

void fillSceneArguments(SceneArguments &scene, BakedVolume &baked, const RaycastSettings &settings,
                        ImageSampling sampling) {
    const Volume &volume = baked.volume;
    const TransferFunction &transferFunction = baked.transferFunction;
    const ViewPlane plane = makeViewPlane(settings.camera, settings.width, settings.height);
    const auto box = clippingBox(volume);
    const double step = sampleStep(volume, settings.stepVoxels);
    scene.width = cl_uint(settings.width);
    scene.height = cl_uint(settings.height);
    scene.eye = float4Of(plane.eye);
    scene.topLeft = float4Of(plane.topLeft);
    scene.pixelDx = float4Of(plane.pixelDx);
    scene.pixelDy = float4Of(plane.pixelDy);
    scene.boxMin = float4Of(box[0]);
    scene.boxMax = float4Of(box[1]);
    scene.origin = float4Of(volume.origin);
    scene.spacing = float4Of(volume.spacing, 1.0);
    scene.dims = cl_int4{{volume.dims[0], volume.dims[1], volume.dims[2], 1}};
    scene.step = float(step);
    scene.opacityRatio = float(step / transferFunction.unitDistance);
    scene.background = float4Of(premultiplied(settings.background));
    scene.shading = float4Of(glm::dvec4(settings.shading.ambient, settings.shading.diffuse,
                                        settings.shading.specular, settings.shading.shininess));
    scene.lights.clear();
    for (const auto &light : shadingLights(settings)) {
        scene.lights.push_back(float4Of(light[0]));
        scene.lights.push_back(float4Of(light[1]));
    }
    const glm::ivec3 counts = blockCounts(volume.dims);
    scene.blockCounts = cl_int4{{counts.x, counts.y, counts.z, kBlockVoxels}};
    scene.skipEmptySpace = settings.emptySpaceSkipping;
    const std::array<uint32_t, 2> key = philoxKey(settings.seed);
    scene.jitterSeed = cl_uint2{{key[0], key[1]}};
    scene.cachedGradients = settings.gradients == GradientMode::Cached && settings.shading.enabled;
    if (scene.cachedGradients && !baked.gradients) baked.gradients = computeGradientCache(volume);
    if (scene.cachedGradients) scene.gradientScale = float4Of(glm::dvec3(baked.gradients->scale));
    if (settings.samples == SampleFormat::Auto && !baked.autoSampleFormat)
        baked.autoSampleFormat = resolveSampleFormat(SampleFormat::Auto, volume);
    const SampleFormat samples = settings.samples == SampleFormat::Auto ? *baked.autoSampleFormat : settings.samples;
    scene.unorm16 = samples == SampleFormat::Unorm16;
    bool sampleImage = sampling.images;
    if (scene.unorm16 && sampleImage && !sampling.unorm16Images) {
        if (settings.sampling == VolumeSampling::Image)
            throw InputError("samples: \"unorm16\" with image sampling needs 16-bit 3D images (CL_R, "
                             "CL_UNORM_INT16), which a selected device does not read; use \"float\" or buffer sampling");
        sampleImage = false;
    }
    scene.sampleImage = sampleImage;
    scene.sampleDecode = cl_float2{{0.0f, 1.0f}};
    if (scene.unorm16) {
        // A hardware filter cannot keep the NaN code out of its interpolation.
        if (sampleImage && baked.volumeHasNaN)
            throw InputError("samples: \"unorm16\" with image sampling needs a volume without NaN voxels (" +
                             volume.source + " has some); use \"float\" or buffer sampling");
        baked.prepareSamples16();
        // An image returns code / 65535 (CL_UNORM_INT16), a buffer the code.
        const float codeScale = sampleImage ? 65535.0f : 1.0f;
        scene.sampleDecode = cl_float2{{baked.samples16->lo, baked.samples16->step * codeScale}};
    }
}

BuildOptions sceneDefines(const SceneArguments &scene, const RaycastSettings &settings, bool earlyTermination) {
    BuildOptions options;
    options.define("TF_SAMPLE_IMAGE", scene.sampleImage)
        .define("TF_SHADING", settings.shading.enabled)
        .define("TF_LIGHT_COUNT", scene.lights.size() / 2)
        .define("TF_EARLY_TERMINATION", earlyTermination)
        .define("TF_SKIP_EMPTY", scene.skipEmptySpace)
        .define("TF_CACHED_GRADIENT", scene.cachedGradients)
        .define("TF_OPACITY_TABLE", scene.opacityTable)
        .define("TF_SAMPLES_UNORM16", scene.unorm16)
        .define("TF_BLOCK_VOXELS", kBlockVoxels);
    return options;
}

void VolumeUploads::prepare(DeviceContext &device, const BakedVolume &baked, const SceneArguments &scene) {
    const Volume &volume = baked.volume;
    const std::vector<glm::vec4> &tableEntries = baked.table;
    const size_t nx = size_t(volume.dims[0]), ny = size_t(volume.dims[1]), nz = size_t(volume.dims[2]);
    if (!scene.unorm16 && scene.sampleImage && !volumeImage)
        volumeImage = device.createImage3D("volume " + volume.source, nx, ny, nz, volume.values.data());
    if (!scene.unorm16 && !scene.sampleImage && !volumeBuffer)
        volumeBuffer = device.createBuffer("volume " + volume.source, volume.values.size() * sizeof(float),
                                           CL_MEM_READ_ONLY, volume.values.data());
    if (scene.unorm16) {
        const std::vector<uint16_t> &codes = baked.samples16->codes;
        if (scene.sampleImage && !volumeImage16)
            volumeImage16 = device.createImage3D("volume " + volume.source + " (16 bits)", nx, ny, nz, codes.data(),
                                                 CL_UNORM_INT16);
        if (!scene.sampleImage && !volumeBuffer16)
            volumeBuffer16 = device.createBuffer("volume " + volume.source + " (16 bits)", codes.size() * sizeof(uint16_t),
                                                 CL_MEM_READ_ONLY, codes.data());
    }
    const std::vector<uint8_t> &blockOccupancy = scene.unorm16 ? baked.occupancy16 : baked.occupancy;
    const size_t tableBytes = tableEntries.size() * sizeof(glm::vec4);
    if (!table || table.bytes() != tableBytes) {
        table = device.createBuffer("transfer-function table", tableBytes, CL_MEM_READ_ONLY);
        tableVersion = 0;
    }
    if (!occupancy || occupancy.bytes() != blockOccupancy.size() || occupancyUnorm16 != scene.unorm16) {
        if (!occupancy || occupancy.bytes() != blockOccupancy.size())
            occupancy = device.createBuffer("block occupancy", blockOccupancy.size(), CL_MEM_READ_ONLY);
        occupancyUnorm16 = scene.unorm16;
        tableVersion = 0;
    }
    if (tableVersion != baked.tableVersion) {
        device.write(table, tableEntries.data(), tableBytes);
        device.write(occupancy, blockOccupancy.data(), blockOccupancy.size());
        tableVersion = baked.tableVersion;
    }
    if (scene.cachedGradients && baked.gradients &&
        (!gradients || gradients.bytes() != baked.gradients->voxels.size() * sizeof(cl_short4)))
        gradients = device.createBuffer("gradients " + volume.source, baked.gradients->voxels.size() * sizeof(cl_short4),
                                        CL_MEM_READ_ONLY, baked.gradients->voxels.data());
    if (!gradients) gradients = device.createBuffer("gradients placeholder", sizeof(cl_short4), CL_MEM_READ_ONLY);
    if (scene.opacityTable && (!correctedTable || correctedTable.bytes() != tableBytes || correctedVersion != baked.tableVersion ||
                               correctedRatio != scene.opacityRatio)) {
        if (!correctedTable || correctedTable.bytes() != tableBytes) correctedTable = device.createBuffer("corrected transfer-function table", tableBytes, CL_MEM_READ_ONLY);
        const std::vector<glm::vec4> corrected = correctTableOpacity(tableEntries, scene.opacityRatio);
        device.write(correctedTable, corrected.data(), tableBytes);
        correctedVersion = baked.tableVersion;
        correctedRatio = scene.opacityRatio;
    }
    const size_t lightBytes = std::max<size_t>(scene.lights.size(), 2) * sizeof(cl_float4);
    if (!lights || lights.bytes() < lightBytes) {
        lights = device.createBuffer("lights", lightBytes, CL_MEM_READ_ONLY);
        lightsHeld.clear();
    }
    // Called for every generation's launch: the lights go up only when they changed, so that a
    // frame's generations do not each wait for a host-to-device copy.
    const auto same = [](const cl_float4 &a, const cl_float4 &b) { return std::memcmp(&a, &b, sizeof a) == 0; };
    if (!scene.lights.empty() && !std::equal(scene.lights.begin(), scene.lights.end(), lightsHeld.begin(),
                                             lightsHeld.end(), same)) {
        device.write(lights, scene.lights.data(), scene.lights.size() * sizeof(cl_float4));
        lightsHeld = scene.lights;
    }
}

void addSceneArguments(KernelArgs &args, const Buffer &output, const SceneArguments &scene,
                       const VolumeUploads &uploads, const std::vector<glm::vec4> &tableEntries,
                       const std::array<double, 2> &tableRange, float earlyTermination) {
    args.add(output).add(scene.width).add(scene.height);
    args.add(scene.eye).add(scene.topLeft).add(scene.pixelDx).add(scene.pixelDy);
    args.add(scene.boxMin).add(scene.boxMax).add(scene.origin).add(scene.spacing).add(scene.dims);
    if (scene.sampleImage)
        args.add(scene.unorm16 ? uploads.volumeImage16 : uploads.volumeImage);
    else
        args.add(scene.unorm16 ? uploads.volumeBuffer16 : uploads.volumeBuffer);
    const float tableLo = float(tableRange[0]), scale = float(tableScale(tableEntries, tableRange));
    args.add(scene.opacityTable ? uploads.correctedTable : uploads.table).add(cl_uint(tableEntries.size())).add(tableLo).add(scale);
    args.add(scene.step).add(scene.opacityRatio).add(earlyTermination);
    args.add(scene.background).add(scene.shading).add(uploads.lights);
    args.add(uploads.occupancy).add(scene.blockCounts).add(scene.jitterSeed);
    args.add(uploads.gradients).add(scene.gradientScale).add(scene.sampleDecode);
}

ImageSampling sampleWithImages(Executor &executor, const Volume &volume, bool volumeHasNaN, VolumeSampling sampling) {
    bool allImages = true, allUnorm16 = true;
    bool allGpuImages = !volumeHasNaN && volume.dims[0] > 1 && volume.dims[1] > 1 && volume.dims[2] > 1;
    for (size_t d = 0; d < executor.deviceCount(); ++d) {
        DeviceContext &device = executor.device(d);
        const DeviceCapabilities &caps = device.caps();
        const bool images = caps.images && volume.dims[0] <= int(caps.image3dMax[0]) &&
                            volume.dims[1] <= int(caps.image3dMax[1]) && volume.dims[2] <= int(caps.image3dMax[2]) &&
                            device.readsImage3D(CL_FLOAT);
        allImages = allImages && images;
        allUnorm16 = allUnorm16 && images && device.readsImage3D(CL_UNORM_INT16);
        allGpuImages = allGpuImages && images && caps.type == DeviceType::Gpu;
    }
    switch (sampling) {
    case VolumeSampling::Buffer:
        return {};
    case VolumeSampling::Image:
        if (!allImages)
            throw InputError("sampling: 3D images were requested but a selected device has no image support "
                             "(CL_R, CL_FLOAT) or the volume exceeds its 3D image size");
        return {true, allUnorm16};
    case VolumeSampling::Auto:
        break;
    }
    return {allGpuImages, allGpuImages && allUnorm16};
}

}  // namespace tierflow::raycast_detail
