# Shell helpers shared by the bench/run_*.sh scripts (sourced, not run).

# One line naming this machine, for the benchmark tables.
machine_description() {
  echo "$(nproc)-core $(grep -m1 'model name' /proc/cpuinfo | sed 's/.*: //'), $(. /etc/os-release && echo "$PRETTY_NAME")"
}

# The Middlebury scene NAME (temple or dino) of the shared data DATA: sets scene_dir, scene_par (its exact
# cameras, *_par.txt) and scene_bbox (the published bounding box, "xmin ymin zmin xmax ymax zmax"). Returns 1
# for any other name.
middlebury_scene() {  # NAME DATA
  case "$1" in
    temple) scene_dir="$2/templeSparseRing"; scene_par="templeSR_par.txt"
            scene_bbox="-0.073568 0.021728 -0.012445 0.028855 0.181892 0.062736" ;;
    dino) scene_dir="$2/dinoSparseRing"; scene_par="dinoSR_par.txt"
          scene_bbox="-0.061897 -0.018874 -0.057845 0.010897 0.068227 0.015495" ;;
    *) return 1 ;;
  esac
}

# The time of a stage in an mvs2-pipeline summary ("53.2 s", "1 min 34 s").
stage_time() {  # LOG STAGE
  awk -v s="$2" '$1 == s && ($2 == "ran" || $2 == "skipped") {
    line = $0; sub(/^ *[a-z]+ +(ran|skipped) +/, "", line); split(line, parts, "  "); print parts[1]; exit }' "$1"
}

# Replaces the section of markdown file DOCS that starts with the line HEADING (up to the next "## " heading)
# by SECTION, or appends SECTION when there is none. The file is replaced in one rename.
replace_docs_section() {  # DOCS HEADING SECTION
  local docs="$1" heading="$2" tmp
  tmp="$(mktemp "$(dirname "$docs")/.section.XXXXXX")"
  printf '%s\n' "$3" > "$tmp.section"
  awk -v heading="$heading" -v file="$tmp.section" '
    BEGIN { while ((getline line < file) > 0) section = section line "\n" }
    $0 == heading { printf "%s", section; skip = 1; done = 1; next }
    skip && /^## / { skip = 0; print "" }
    !skip { print }
    END { if (!done) printf "\n%s", section }' "$docs" > "$tmp"
  chmod --reference="$docs" "$tmp"
  mv "$tmp" "$docs"
  rm -f "$tmp.section"
}
