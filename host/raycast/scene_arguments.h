#pragma once
// Internal: what the ray caster (raycaster.cpp) and the global illuminator (illumination.cpp)
// pass to their kernels in the same way: the scene arguments of RC_SCENE_PARAMS (cl/raycast.cl),
// each device's copies of the volume, table and lights, and the choice of image or buffer
// sampling. One place, so that a fix to one renderer's set-up reaches the other.

#include <CL/cl.h>
#include <glm/glm.hpp>

#include <array>
#include <optional>
#include <vector>

#include "dispatcher/build_options.h"
#include "dispatcher/cl_handle.h"
#include "dispatcher/device_context.h"
#include "dispatcher/executor.h"
#include "host/core/cl_vector.h"
#include "host/raycast/empty_space.h"
#include "host/raycast/gradient_cache.h"
#include "host/raycast/raycaster.h"

namespace tierflow::raycast_detail {

/// What a volume renderer keeps of its inputs: copies of the volume and transfer function (the
/// uploads happen lazily, per device, on the first render that uses one, so the caller's objects
/// need not outlive the constructor), the table baked from them and whether any voxel is NaN.
struct BakedVolume {
    Volume volume;
    TransferFunction transferFunction;
    std::vector<glm::vec4> table;
    std::array<double, 2> tableRange{0.0, 0.0};
    bool volumeHasNaN = false;
    /// Names the table's contents: each device re-uploads it when its copy is older.
    uint64_t tableVersion = 1;
    /// Empty-space skipping: the blocks' scalar ranges (once per volume) and which blocks the
    /// table makes visible (re-classified with the table, so it shares tableVersion).
    BlockRanges blocks;
    std::vector<uint8_t> occupancy;
    /// Gradients once per volume, computed by the first frame that asks for them.
    std::optional<GradientCache> gradients;
    /// SampleFormat::Auto's answer (resolveSampleFormat), found by the first frame that asks:
    /// a pass over every voxel that a scene of float samples never pays.
    std::optional<SampleFormat> autoSampleFormat;
    /// 16-bit samples, made by the first frame that asks for them, with their own block ranges
    /// (decoded values) and occupancy (re-classified with the table, as `occupancy` is).
    std::optional<Unorm16Samples> samples16;
    BlockRanges blocks16;
    std::vector<uint8_t> occupancy16;

    BakedVolume(const Volume &volume, const TransferFunction &transferFunction);
    /// Re-bakes the table for a new transfer function; the volume's uploads stay.
    void setTransferFunction(const TransferFunction &transferFunction);
    /// Makes samples16, blocks16 and occupancy16 unless they are there.
    void prepareSamples16();
};

/// RC_SCENE_PARAMS in host form (the output buffer, volume and table come from VolumeUploads).
struct SceneArguments {
    cl_uint width = 0, height = 0;
    cl_float4 eye{}, topLeft{}, pixelDx{}, pixelDy{}, boxMin{}, boxMax{}, origin{}, spacing{};
    cl_int4 dims{};
    float step = 0.0f, opacityRatio = 0.0f;
    cl_float4 background{}, shading{};
    std::vector<cl_float4> lights;  ///< two per light: direction towards it, radiance
    bool sampleImage = false;
    cl_int4 blockCounts{};          ///< the block grid (empty_space.h), w = kBlockVoxels
    bool skipEmptySpace = true;
    cl_uint2 jitterSeed{};          ///< RaycastSettings::seed as a Philox key
    bool cachedGradients = false;   ///< RaycastSettings::gradients == Cached
    cl_float4 gradientScale{};      ///< GradientCache::scale
    /// OpacityCorrection::Table: the kernels read a copy of the table whose opacities are
    /// corrected for opacityRatio (VolumeUploads::correctedTable). The local ray caster only.
    bool opacityTable = false;
    /// RaycastSettings::samples resolved: the volume as 16-bit codes (TF_SAMPLES_UNORM16), decoded
    /// as sampleDecode.x + interpolated code * sampleDecode.y ((0, 1) and unused for float).
    bool unorm16 = false;
    cl_float2 sampleDecode{{0.0f, 1.0f}};
};

/// What the selected devices can sample the volume from, as sampleWithImages() decides.
struct ImageSampling {
    bool images = false;         ///< 3D images (CL_R, CL_FLOAT) on every device
    bool unorm16Images = false;  ///< and CL_R, CL_UNORM_INT16 images too, for 16-bit samples
};

/// Fills `scene` for a frame (computing the volume's gradient cache when the settings first ask
/// for it). 16-bit samples fall back to buffers where a device samples float images but cannot
/// read 16-bit ones, unless the settings insist on images (then an InputError).
void fillSceneArguments(SceneArguments &scene, BakedVolume &baked, const RaycastSettings &settings,
                        ImageSampling sampling);

/// cl/common.cl's feature defines for this scene: TF_SAMPLE_IMAGE, TF_SHADING, TF_LIGHT_COUNT,
/// TF_EARLY_TERMINATION, TF_SKIP_EMPTY, TF_CACHED_GRADIENT and TF_SAMPLES_UNORM16. The global illuminator passes earlyTermination false (it never stops a
/// ray early, see addSceneArguments).
BuildOptions sceneDefines(const SceneArguments &scene, const RaycastSettings &settings, bool earlyTermination);

/// One device's copies of the volume (buffer or image), the transfer-function table and the
/// lights; the volume and table are uploaded once, the lights when they change.
struct VolumeUploads {
    Buffer volumeBuffer;
    Image volumeImage;
    Buffer volumeBuffer16;     ///< SceneArguments::unorm16: the codes
    Image volumeImage16;       ///< the same as a CL_UNORM_INT16 image
    bool occupancyUnorm16 = false;  ///< whether `occupancy` holds BakedVolume::occupancy16
    Buffer table;
    uint64_t tableVersion = 0;  ///< the BakedVolume::tableVersion `table` and `occupancy` hold
    Buffer occupancy;           ///< one byte per block
    Buffer gradients;           ///< GradientCache::voxels once used, else a placeholder of one entry
    Buffer lights;
    std::vector<cl_float4> lightsHeld;  ///< what `lights` holds: prepare() runs every generation
    /// SceneArguments::opacityTable: the table with corrected opacities, for the ratio and table
    /// version it was baked for.
    Buffer correctedTable;
    float correctedRatio = -1.0f;
    uint64_t correctedVersion = 0;

    void prepare(DeviceContext &device, const BakedVolume &baked, const SceneArguments &scene);
};

/// Adds the arguments of RC_SCENE_PARAMS, from `output` to `sampleDecode`, in their order.
void addSceneArguments(KernelArgs &args, const Buffer &output, const SceneArguments &scene,
                       const VolumeUploads &uploads, const std::vector<glm::vec4> &tableEntries,
                       const std::array<double, 2> &tableRange, float earlyTermination);

/// Image sampling for every device or for none (the variant is a build option of the graph):
/// Image insists (an InputError when a device cannot), Buffer refuses, and Auto takes images only
/// when every device is a GPU with image support and the volume suits the hardware filter: no
/// NaN voxels (a filtered NaN is implementation-defined, where the model says any sample
/// touching one is empty) and no single-layer axis (some drivers reject 3D images of depth 1).
/// Image support is what each device reports for the formats used, asked of its context.
ImageSampling sampleWithImages(Executor &executor, const Volume &volume, bool volumeHasNaN, VolumeSampling sampling);

}  // namespace tierflow::raycast_detail
