# The chair seat stage by stage: `make` in this folder (or `make -C samples/chair_seat`).
#
#   samples.npz -> amap.npz -> paths.json -> program.ngc (+ cl.apt) -> program.report.json
#
# Every stage command reuses its artifact when the inputs it came from did not
# change and then refreshes the artifact's timestamp, so touching a file without
# changing it reruns the commands (each finds its artifact current) and the next
# `make` has nothing to do. A program that fails verification gets its report
# as program.UNSAFE.report.json (exit 3): the target program.report.json is
# missing, so make fails now and on every later run until the program verifies.
# The stages form one chain, so `make -j` runs one command at a time in $(OUT)
# (a second command there would find the folder locked).
#
# Variables: JOB, its INPUTS (the files it names), OUT (the output folder),
# SCULPTCAM (the command) and FLAGS (added to every command, e.g. -q or --workers 2):
#   make JOB=other.yaml INPUTS=other.surface.yaml OUT=out/other FLAGS=-q

SCULPTCAM ?= sculptcam
JOB ?= job.yaml
INPUTS ?= chair_seat.surface.yaml arch.stl
OUT ?= out
FLAGS ?=

# a recipe that fails leaves no target behind that make would take as built
.DELETE_ON_ERROR:

.PHONY: all clean

all: $(OUT)/program.report.json

$(OUT)/samples.npz: $(JOB) $(INPUTS)
	$(SCULPTCAM) sample $(JOB) -o $(OUT) $(FLAGS)

$(OUT)/amap.npz: $(OUT)/samples.npz $(JOB) $(INPUTS)
	$(SCULPTCAM) amap $(JOB) -o $(OUT) $(FLAGS)

$(OUT)/paths.json: $(OUT)/amap.npz $(JOB)
	$(SCULPTCAM) paths $(JOB) -o $(OUT) $(FLAGS)

$(OUT)/program.ngc: $(OUT)/paths.json $(JOB) $(INPUTS)
	$(SCULPTCAM) post $(OUT)/paths.json --job $(JOB) -o $@ --apt $(OUT)/cl.apt $(FLAGS)

$(OUT)/program.report.json: $(OUT)/program.ngc $(JOB) $(INPUTS)
	$(SCULPTCAM) verify $(JOB) --program $(OUT)/program.ngc -o $(OUT) $(FLAGS)

clean:
	rm -f $(addprefix $(OUT)/,samples.npz amap.npz paths.json program.ngc cl.apt \
	  program.post.json program.report.json program.report.md program.UNSAFE.report.json \
	  program.UNSAFE.report.md program.remaining.png)
