# The Robota reference firmware (docs/firmware.md).
#   make            build/robota-fw, the host board (a process on a pty or TCP)
#   make test       build and run the C unit tests, with the frames of docs/protocol.md
#   make avr        cross-compile the protocol core for an ATmega2560 (avr-gcc) and print its size
#   make FAULT=-DFAULT_NO_WATCHDOG   a planted fault, for checking the checker
#   make BUILD=dir  build elsewhere (the Python tests build into a temporary folder)
CC ?= cc
BUILD ?= build
CFLAGS = -std=c99 -Wall -Wextra -Werror -O2 $(FAULT)
DOC = ../docs/protocol.md
CORE = protocol.c protocol.h board.h

all: $(BUILD)/robota-fw

$(BUILD):
	mkdir -p $(BUILD)

$(BUILD)/robota-fw: $(CORE) board_posix.c | $(BUILD)
	$(CC) $(CFLAGS) -o $@ protocol.c board_posix.c -lm

# The doc's frames, extracted (never retyped): every `$...*XXXX`, and section 11's listing.
$(BUILD)/doc_frames.txt: $(DOC) | $(BUILD)
	grep -o '\$$[0-9][0-9]* [A-Z_][^*]*\*[0-9A-Fa-f]\{4\}' $(DOC) > $@
$(BUILD)/doc_session.txt: $(DOC) | $(BUILD)
	sed -n '/^## 11\./,/^## 12\./p' $(DOC) | grep '^[<>] \$$' > $@

# The tests present themselves as the doc's robot (fw sim-1.2.0) so its listing compares byte
# for byte.
$(BUILD)/test_protocol: $(CORE) tests/test_protocol.c tests/test_board.c tests/test_board.h | $(BUILD)
	$(CC) $(CFLAGS) -DROBOTA_FW_VERSION='"sim-1.2.0"' -o $@ protocol.c tests/test_protocol.c tests/test_board.c

test: $(BUILD)/test_protocol $(BUILD)/doc_frames.txt $(BUILD)/doc_session.txt $(BUILD)/robota-fw
	$(BUILD)/test_protocol $(BUILD)/doc_frames.txt $(BUILD)/doc_session.txt

# ATmega2560 (8 KiB RAM): a smaller reply pool and TX ring (docs/firmware.md, "RAM").
AVR_CFLAGS = -std=c99 -Wall -Wextra -Werror -Os -mmcu=atmega2560 -DROBOTA_MEMORY_POOL=2048 -DROBOTA_TX_BUF=512
avr: | $(BUILD)
	@if command -v avr-gcc >/dev/null 2>&1; then \
	  avr-gcc $(AVR_CFLAGS) -c protocol.c -o $(BUILD)/protocol-avr.o && \
	  avr-gcc $(AVR_CFLAGS) -c avr_stub_board.c -o $(BUILD)/avr_stub_board.o && \
	  avr-gcc $(AVR_CFLAGS) -o $(BUILD)/robota-avr.elf $(BUILD)/protocol-avr.o $(BUILD)/avr_stub_board.o && \
	  avr-size -C --mcu=atmega2560 $(BUILD)/robota-avr.elf 2>/dev/null || avr-size $(BUILD)/robota-avr.elf; \
	else echo "avr-gcc not installed: skipping the ATmega2560 build (apt-get install gcc-avr avr-libc)"; fi

clean:
	rm -rf $(BUILD)

.PHONY: all test avr clean
