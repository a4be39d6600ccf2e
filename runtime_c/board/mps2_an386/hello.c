#include <stdio.h>
#include <math.h>
int main(void) { volatile float x = 2.0f; printf("hello %d\n", (int)(1000 * sqrtf(x))); return 7; }
