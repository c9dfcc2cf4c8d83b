"""Survey fixtures written by the tools surveys come from, not by rollo.

LAS/LAZ by laspy (with lazrs for LAZ), GeoTIFF by GDAL (through
rasterio). The surface is z = 100 + 0.1 u + 0.05 v^2 (m) in local
coordinates u = x - 500 000, v = y - 4 100 000 (UTM zone 11 N, EPSG:32611),
over u, v in [0, 10) m; the manifest (manifest.json) says what each file
holds so that the readers' tests can check it.

    python make.py OUT_DIR
"""
import json
import sys
from pathlib import Path

import laspy
import numpy as np
import rasterio
from rasterio.crs import CRS
from rasterio.transform import from_origin

E0, N0 = 500_000.0, 4_100_000.0


def surface(u, v):
    return 100.0 + 0.1 * u + 0.05 * v * v


def las(out, name, version, point_format, compressed, classified, wkt):
    rng = np.random.default_rng(7)
    n = 300
    u = rng.uniform(0.0, 10.0, n)
    v = rng.uniform(0.0, 10.0, n)
    z = surface(u, v)
    cls = np.full(n, 2, dtype=np.uint8)
    if classified:
        # Every fifth point is vegetation (class 5) one metre up, every
        # seventh a building roof (class 6) three metres up.
        cls[::5] = 5
        z[::5] += 1.0
        cls[3::7] = 6
        z[3::7] += 3.0
    else:
        cls[:] = 0
    h = laspy.LasHeader(point_format=point_format, version=version)
    h.scales = np.array([0.001, 0.001, 0.001])
    h.offsets = np.array([E0, N0, 0.0])
    if wkt:
        # The OGC WKT of the CRS in the LASF_Projection VLR (record 2112),
        # as LAS 1.4 wants it for point formats 6-10.
        h.vlrs.append(laspy.vlrs.known.WktCoordinateSystemVlr(CRS.from_epsg(32611).to_wkt()))
        h.global_encoding.wkt = True
    f = laspy.LasData(h)
    f.x = E0 + u
    f.y = N0 + v
    f.z = z
    f.classification = cls
    path = out / name
    f.write(str(path), laz_backend=laspy.LazBackend.Lazrs if compressed else None)
    # What the file holds after the scale's rounding (as read back by laspy).
    back = laspy.read(str(path))
    xs, ys, zs = np.asarray(back.x), np.asarray(back.y), np.asarray(back.z)
    c = np.asarray(back.classification)
    ground = c == 2
    return {
        "points": int(n),
        "ground": int(ground.sum()) if classified else 0,
        "classes": sorted(int(k) for k in set(c.tolist())),
        "first": [float(xs[0]), float(ys[0]), float(zs[0])],
        "first_ground": [float(xs[ground][0]), float(ys[ground][0]), float(zs[ground][0])] if classified else None,
        "sum_z_ground": float(zs[ground].sum()) if classified else float(zs.sum()),
        "crs": "EPSG:32611" if wkt else None,
        "version": version,
        "point_format": point_format,
    }


def tif(out, name, dtype, nodata, scale_z, **layout):
    # 40 x 30 pixels of 0.25 m, north up; the top-left corner at (E0, N0 + 7.5).
    nx, ny, px = 40, 30, 0.25
    cols, rows = np.meshgrid(np.arange(nx), np.arange(ny))
    u = (cols + 0.5) * px
    v = 7.5 - (rows + 0.5) * px
    z = surface(u, v) * scale_z
    if np.dtype(dtype).kind in "iu":
        z = np.round(z)
    data = z.astype(dtype)
    # A hole of nodata (a 3 x 4 block) and one nodata pixel in a corner.
    data[10:13, 20:24] = nodata
    data[0, 0] = nodata
    path = out / name
    with rasterio.open(
        str(path), "w", driver="GTiff", width=nx, height=ny, count=1, dtype=dtype,
        crs=CRS.from_epsg(32611), transform=from_origin(E0, N0 + 7.5, px, px), nodata=nodata,
        **layout,
    ) as dst:
        dst.write(data, 1)
        if scale_z != 1.0:
            # GDAL's band scale (its GDAL_METADATA tag): metres = raw * scale.
            dst.scales = (1.0 / scale_z,)
    valid = data != nodata
    return {
        "width": nx,
        "height": ny,
        "pixel_m": px,
        "valid": int(valid.sum()),
        "sum_z": float(data[valid].astype(np.float64).sum()),
        "pixel_0_1": [E0 + 1.5 * px, N0 + 7.5 - 0.5 * px, float(data[0, 1])],
        "crs": "EPSG:32611",
        "dtype": dtype,
        "z_scale": 1.0 / scale_z,
        "nodata": nodata,
    }


def main():
    out = Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    m = {
        "las12-unclassified.las": las(out, "las12-unclassified.las", "1.2", 1, False, False, False),
        "las14-classified.las": las(out, "las14-classified.las", "1.4", 6, False, True, True),
        "las14-classified.laz": las(out, "las14-classified.laz", "1.4", 6, True, True, True),
        "las12-classified.laz": las(out, "las12-classified.laz", "1.2", 3, True, True, False),
        "dem-float32.tif": tif(out, "dem-float32.tif", "float32", -9999.0, 1.0,
                               tiled=True, blockxsize=16, blockysize=16, compress="deflate"),
        "dem-int16-cm.tif": tif(out, "dem-int16-cm.tif", "int16", -32768, 100.0, compress="lzw"),
    }
    (out / "manifest.json").write_text(json.dumps(m, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    main()
