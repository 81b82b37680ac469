# Sourced by scripts/test and scripts/demo: pins the software Vulkan adapter (lavapipe) and ALSA's
# null device, so that renders and audio behave the same on every machine.
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
icd=$(ls /usr/share/vulkan/icd.d/lvp_icd.*.json 2>/dev/null | head -n1 || true)
if [ -n "$icd" ]; then
    export VK_ICD_FILENAMES="$icd"
    export VK_DRIVER_FILES="$icd"
fi
export WGPU_BACKEND=vulkan
export WGPU_ADAPTER_NAME=llvmpipe
mkdir -p "$root/target"
printf 'pcm.!default { type null }\nctl.!default { type hw card 0 }\n' > "$root/target/asound-null.conf"
export ALSA_CONFIG_PATH="$root/target/asound-null.conf"
# Mesa's window-system code warns on every device creation without a runtime dir.
if [ -z "${XDG_RUNTIME_DIR:-}" ] || [ ! -d "${XDG_RUNTIME_DIR}" ]; then
    export XDG_RUNTIME_DIR="$root/target/xdg-runtime"
    mkdir -p "$XDG_RUNTIME_DIR" && chmod 700 "$XDG_RUNTIME_DIR"
fi
