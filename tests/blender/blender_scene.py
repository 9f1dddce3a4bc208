"""What the headless Blender scripts of tests/blender share: reading a CGAL OFF mesh, making it a
Blender object, and installing the add-on from the built zip. Imported by addon_test.py,
ui_test.py and screenshot.py (each puts this folder on sys.path first)."""
import bpy


def read_off(path):
    """(vertices, faces) of an OFF file: polygons kept as they are (Blender takes n-gons)."""
    words = []
    with open(path) as f:
        for line in f:
            words.extend(line.split("#", 1)[0].split())
    if not words or not words[0].endswith("OFF"):
        raise RuntimeError(f"{path}: not an OFF file")
    nv, nf = int(words[1]), int(words[2])
    verts = [tuple(float(w) for w in words[4 + 3 * i:7 + 3 * i]) for i in range(nv)]
    pos, faces = 4 + 3 * nv, []
    for _ in range(nf):
        k = int(words[pos])
        faces.append(tuple(int(w) for w in words[pos + 1:pos + 1 + k]))
        pos += 1 + k  # OFF faces may carry a colour after the indices; CGAL's meshes do not
    return verts, faces


def add_mesh_object(name, path, matrix=None):
    """The OFF file at `path` as a new object `name`, linked, selected alone and active."""
    verts, faces = read_off(path)
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(verts, [], faces)
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    if matrix is not None:
        obj.matrix_world = matrix
    for o in bpy.context.view_layer.objects:
        if o is not None:  # right after clear_objects() the layer still lists the removed ones
            o.select_set(False)
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    bpy.context.view_layer.update()
    return obj


def install_addon(zip_path, binary):
    """Installs and enables the add-on from `zip_path`, with `binary` as its dragd3d."""
    bpy.ops.preferences.addon_install(filepath=zip_path, overwrite=True)
    bpy.ops.preferences.addon_enable(module="dragd3d_blender")
    bpy.context.preferences.addons["dragd3d_blender"].preferences.binary = binary


def clear_objects():
    for o in list(bpy.data.objects):
        bpy.data.objects.remove(o)

