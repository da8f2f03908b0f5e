/* STM32F405RG (netduinoplus2 under QEMU): 1 MB flash at 0x08000000, 128 KB SRAM (SRAM1 + SRAM2) at
 * 0x20000000. Flash sector 11 (128 KB at 0x080E0000) is the store: the parameter set and the lookup table
 * (port/common/mrs_store.h), written by the host, never by the linker. The image is FLASH (sectors 0-10, at most
 * 896 KB): the vector table, then the image header (mrs_image.h), then the build-id note and the code. The 64 KB
 * CCM RAM at 0x10000000 is not used. No heap: there is no heap section, and the Makefile wraps every allocator so
 * an image that needs one fails to link. The stack grows down from the top of RAM; at least MRS_MIN_STACK bytes
 * must stay free above .bss. */
ENTRY(Reset_Handler)

MEMORY
{
    FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 896K
    STORE (r)   : ORIGIN = 0x080E0000, LENGTH = 128K
    RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 128K
}

_estack = ORIGIN(RAM) + LENGTH(RAM);
_mrs_store_start = ORIGIN(STORE);
_mrs_store_end = ORIGIN(STORE) + LENGTH(STORE);
MRS_MIN_STACK = 8K;

SECTIONS
{
    .isr_vector : ALIGN(4)
    {
        KEEP(*(.isr_vector))
    } > FLASH

    /* The image header (mrs_image.h) right after the vector table: magic, version, board id, and the size and CRC
     * that firmware/tools/seal_image.py writes after linking (arm-none-eabi-objcopy --update-section). */
    .mrs_image_header : ALIGN(4)
    {
        KEEP(*(.mrs_image_header))
    } > FLASH
    ASSERT(ADDR(.mrs_image_header) == ORIGIN(FLASH) + 0x188, "image header not right after the 98-entry vector table (MRS_IMAGE_HEADER_OFFSET)")
    ASSERT(SIZEOF(.mrs_image_header) == 20, "image header is not the 20 bytes of mrs_image_header_t")

    .note.gnu.build-id : ALIGN(4)
    {
        _mrs_build_id = .;
        KEEP(*(.note.gnu.build-id))
    } > FLASH

    .text : ALIGN(4)
    {
        *(.text .text.*)
        *(.rodata .rodata.*)
        . = ALIGN(4);
    } > FLASH

    .ARM.exidx : ALIGN(4)
    {
        *(.ARM.exidx* .gnu.linkonce.armexidx.*)
    } > FLASH

    _sidata = LOADADDR(.data);

    .data : ALIGN(4)
    {
        _sdata = .;
        *(.data .data.*)
        . = ALIGN(4);
        _edata = .;
    } > RAM AT > FLASH

    .bss (NOLOAD) : ALIGN(4)
    {
        _sbss = .;
        *(.bss .bss.*)
        *(COMMON)
        . = ALIGN(4);
        _ebss = .;
    } > RAM

    ASSERT(_estack - _ebss >= MRS_MIN_STACK, "RAM: less than MRS_MIN_STACK left for the stack")

    /DISCARD/ :
    {
        *(.init .fini .preinit_array .init_array .fini_array)
    }
}
