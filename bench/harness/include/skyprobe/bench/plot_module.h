/* The C interface of libskyprobe_plot.so, the bench's PNG plot renderer. It is a separate module
 * because drawing text needs OpenImageIO, which on Debian pulls in ~220 shared libraries (OpenCV,
 * FFmpeg, GDAL, ...) and ~0.4 s of CPU to load and relocate them: `skyprobe` dlopens it only when it
 * writes a plot, so every other command starts without them. A plain C interface keeps the module
 * independent of the C++ ABI of the program loading it. */
#ifndef SKYPROBE_PLOT_MODULE_H
#define SKYPROBE_PLOT_MODULE_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Raised whenever a struct below or a function's meaning changes; the loader refuses a module
 * built with another version rather than pass it structs it would misread. */
#define SKYPROBE_PLOT_ABI_VERSION 1
#define SKYPROBE_PLOT_MODULE_FILE "libskyprobe_plot.so"

typedef struct SkyprobePlotPoint {
    double x_s;        /* run time, seconds (log axis) */
    double y_rel;      /* relative error (log axis) */
    float rgb[3];      /* colour, 0..1 */
    const char* label; /* drawn next to the point */
} SkyprobePlotPoint;

typedef struct SkyprobePlotLegendEntry {
    float rgb[3];
    const char* name;
} SkyprobePlotLegendEntry;

typedef struct SkyprobePlot {
    const SkyprobePlotPoint* points;
    size_t point_count;
    const SkyprobePlotLegendEntry* legend;
    size_t legend_count;
    const char* title;
    const char* x_axis;
    const char* y_axis;
    const char* png_path;
} SkyprobePlot;

/* Return values of skyprobe_plot_write_png. */
#define SKYPROBE_PLOT_WRITTEN 0
#define SKYPROBE_PLOT_WRITTEN_WITHOUT_TEXT 1 /* no usable font: points and axes only */
#define SKYPROBE_PLOT_FAILED (-1)            /* `error` holds why (NUL-terminated, truncated) */

typedef int (*SkyprobePlotAbiVersionFn)(void);
typedef int (*SkyprobePlotWritePngFn)(const SkyprobePlot* plot, char* error, size_t error_size);

int skyprobe_plot_abi_version(void);
/* Log-log axes in whole decades around the data; non-positive or non-finite coordinates are
 * clamped to the axis floor so a perfect score stays visible. Never throws. */
int skyprobe_plot_write_png(const SkyprobePlot* plot, char* error, size_t error_size);

#ifdef __cplusplus
}
#endif

#endif
