# The consumer built with pkg-config only (PKG_CONFIG_PATH points at the
# installed prefix's lib/pkgconfig). Output goes to $(O).
#   make -f tests/consumer/Makefile O=/tmp/out
O ?= .
SRC := $(dir $(lastword $(MAKEFILE_LIST)))consumer.c
PKG_CONFIG ?= pkg-config
CC ?= cc
CFLAGS ?= -O2
WARN := -std=c11 -Wall -Wextra -pedantic -Werror

CFLAGS_PC := $(shell $(PKG_CONFIG) --cflags btfkit-vk vulkan)
LIBS_SHARED := $(shell $(PKG_CONFIG) --libs btfkit-vk vulkan)
# Static: the archives by path, then everything their .pc files declare
# private (libpng, libjpeg, OpenEXR, zlib, libm, threads).
LIBDIR := $(shell $(PKG_CONFIG) --variable=libdir btfkit-vk)
LIBS_STATIC := $(LIBDIR)/libbtf_vk.a $(LIBDIR)/libbtf_fit.a \
	$(filter-out -lbtf_vk -lbtf_fit,$(shell $(PKG_CONFIG) --static --libs btfkit-vk vulkan))

all: $(O)/consumer-pc $(O)/consumer-pc-static

$(O)/consumer-pc: $(SRC)
	$(CC) $(CFLAGS) $(WARN) $(CFLAGS_PC) -o $@ $< $(LIBS_SHARED)

$(O)/consumer-pc-static: $(SRC)
	$(CC) $(CFLAGS) $(WARN) $(CFLAGS_PC) -o $@ $< $(LIBS_STATIC)

.PHONY: all
